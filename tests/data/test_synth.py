import numpy as np
import pytest

from gaitcast.data import gait_labels
from gaitcast.data.synth import draw_subject, generate, generate_recording
from gaitcast.errors import ConfigError


def test_deterministic_for_a_seed(small_synth):
    again = generate(subjects=3, speeds=(3.0,), trials=2, duration_s=20, seed=0)
    for a, b in zip(small_synth, again):
        np.testing.assert_array_equal(a.emg, b.emg)
        np.testing.assert_array_equal(a.angle, b.angle)
    other = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=20, seed=1)
    assert not np.array_equal(other[0].emg, small_synth[0].emg)


def test_shapes_rates_and_names(small_synth):
    r = small_synth[0]
    assert len(small_synth) == 6 and small_synth.subjects() == ["S01", "S02", "S03"]
    assert r.emg.shape == (24000, 8) and r.emg.dtype == np.float32 and r.angle.shape == (1200,)
    assert (r.emg_fs, r.angle_fs, r.channels) == (1200.0, 60.0, ("RF", "VL", "VM", "TA", "BF", "ST", "GM", "GL"))


@pytest.mark.parametrize("speed,lo,hi", [(2.5, 1.15, 1.65), (4.0, 0.9, 1.3)])
def test_stride_durations_plausible_per_speed(speed, lo, hi):
    ds = generate(subjects=2, speeds=(speed,), trials=1, duration_s=20, seed=4, channels=("RF", "BF"))
    for r in ds:
        lab = gait_labels(r)
        d = np.diff(lab.cycles, axis=1).ravel() / r.emg_fs
        assert lo < np.median(d) < hi
        assert 0.005 < d.std() / d.mean() < 0.08  # stride-to-stride variability, a few percent


def test_emg_leads_angle_by_the_emd():
    p = draw_subject(0, 0, ("RF", "BF"))
    a0 = generate_recording(p, 3.0, 0, 10, ("RF", "BF"), 1000.0, 100.0, emd_s=0.0)
    a1 = generate_recording(p, 3.0, 0, 10, ("RF", "BF"), 1000.0, 100.0, emd_s=0.08)
    np.testing.assert_array_equal(a0.emg, a1.emg)  # the EMG does not depend on the delay
    # The delayed knee is the undelayed one 80 ms (8 samples at 100 Hz) later (marker noise aside).
    err = a1.angle[8:] - a0.angle[:-8]
    assert np.std(err) < 0.6 and 0.04 <= p.emd_s <= 0.10


def test_configurable_channels_and_rates():
    ds = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=6, channels=("RF", "BF", "VM", "ST"),
                  emg_fs=1000.0, angle_fs=1000.0)
    assert ds[0].emg.shape == (6000, 4) and ds[0].angle.shape == (6000,)


def test_bad_config():
    with pytest.raises(ConfigError):
        generate(subjects=0)
    with pytest.raises(Exception, match="unknown muscle"):
        generate(subjects=1, channels=("RF", "QQ"))


def test_knee_angle_is_predictable_from_emg_envelopes(small_synth):
    """Learnability: the grid's ridge baseline on window features of the last second predicts the
    angle 50 ms ahead on a held-out trial of the same subject (the EMG drives timing and amplitude)."""
    from gaitcast.evaluation.learnability import ridge_r2

    a, b = small_synth.select(subjects=["S02"]).recordings
    r2, rmse = ridge_r2(a, b)
    assert r2 > 0.8 and rmse < 8.0


def test_standing_pauses_get_no_cycles_and_no_windows():
    from gaitcast.data import WindowSpec, window_starts

    r = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=40, seed=0, pauses=2,
                 channels=("RF", "BF"))[0]
    lab = gait_labels(r)
    pauses = r.meta["standing_pauses_s"]
    assert len(pauses) == 2 and lab.n_cycles >= 15
    s = window_starts(r.emg.shape[0], r.emg_fs, WindowSpec(), lab.valid)
    for a, b in pauses:
        i0, i1 = int((a + r.meta["emd_s"]) * r.emg_fs), int((b + r.meta["emd_s"]) * r.emg_fs)
        assert not lab.valid[i0 + 600:i1 - 600].any()  # no cycle invented while standing
        assert not np.any((s + 1200 - 1 + 60 > i0 + 600) & (s + 1200 - 1 + 60 < i1 - 600))
        assert np.ptp(lab.angle[i0 + 600:i1 - 600]) < 3.0   # the knee is still
