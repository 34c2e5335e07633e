import warnings

import numpy as np
import pytest

from gaitcast.data import Recording, decouple, detect_gait_cycles, gait_labels
from gaitcast.data.labels import angle_on_emg_timeline
from gaitcast.errors import DataError



def test_analytic_cosine_recovers_mu_sigma_pattern_exactly(analytic):
    rec = analytic(n_cycles=8, period=1200, mu=30.0, sigma=25.0)
    lab = gait_labels(rec)
    np.testing.assert_array_equal(lab.boundaries, 600 + np.arange(9) * 1200)
    assert lab.n_cycles == 8
    v = lab.valid
    np.testing.assert_array_equal(np.flatnonzero(v), np.arange(600, 600 + 8 * 1200))
    np.testing.assert_allclose(lab.mu[v], 30.0, atol=1e-9)
    np.testing.assert_allclose(lab.sigma[v], 25.0, atol=1e-9)
    i = np.arange(rec.emg.shape[0])
    np.testing.assert_allclose(lab.pattern[v], np.cos(2 * np.pi * (i - 600) / 1200)[v], atol=1e-12)
    np.testing.assert_allclose(lab.phase[v], ((i - 600) % 1200 / 1200)[v], atol=1e-12)
    assert lab.phase[600] == 0.0 and lab.phase[600 + 1199] == 1199 / 1200
    assert np.isnan(lab.pattern[~v]).all()


def test_decouple_uses_cycle_peak_and_valley_per_cycle():
    # Two cycles with different amplitudes: mu and sigma are per cycle.
    t = np.arange(200) / 100
    a = np.concatenate([10 + 20 * np.cos(np.pi * t[:100] * 2), 5 + 40 * np.cos(np.pi * t[:100] * 2), [45.0]])
    lab = decouple(a, np.array([0, 100, 200]))
    assert lab.mu[0] == pytest.approx(20) and lab.sigma[0] == pytest.approx(10)
    assert lab.mu[150] == pytest.approx(40) and lab.sigma[150] == pytest.approx(5)
    assert np.nanmin(lab.pattern) >= -1 and np.nanmax(lab.pattern) <= 1


def test_detection_robust_to_noise_and_double_peaks():
    fs, T = 1000.0, 1100
    i = np.arange(10 * T)
    ph = (i % T) / T
    # Reference-like shape: stance bump (20 deg) and a swing peak (60 deg) with a notch on top.
    a = 20 * np.exp(-((ph - 0.15) / 0.06) ** 2) + 60 * np.exp(-((ph - 0.72) / 0.08) ** 2)
    a -= 3 * np.exp(-((ph - 0.72) / 0.01) ** 2)  # double peak
    a += np.random.default_rng(1).normal(0, 1.0, a.size)
    b = detect_gait_cycles(a, fs)
    assert b.size == 10
    np.testing.assert_array_less(np.abs(np.diff(b) - T), 60)


def test_standing_pause_invents_no_cycles():
    fs, T = 100.0, 110
    ph = (np.arange(6 * T) % T) / T
    walk = 15 * np.sin(2 * np.pi * ph) ** 2 * (ph < 0.5) + 60 * np.exp(-((ph - 0.72) / 0.1) ** 2) + 3
    pause = np.full(500, 3.0)  # 5 s standing
    a = np.concatenate([walk, pause, walk]) + np.random.default_rng(2).normal(0, 0.2, 12 * T + 500)
    rec = Recording(np.zeros((a.size, 1), np.float32) + 0.01, fs, a, fs, ("RF",), "s", "t")
    lab = gait_labels(rec)
    assert lab.n_cycles == 10  # 5 + 5 peak-to-peak cycles, none across the pause
    assert not lab.valid[6 * T + 50: 6 * T + 450].any()
    assert lab.rejected  # the pause-spanning interval is reported


def test_angle_on_emg_timeline_interpolates_and_marks_the_tail():
    rec = Recording(np.zeros((1200, 1), np.float32), 1200.0, np.arange(50.0), 60.0, ("RF",), "s", "t")
    a = angle_on_emg_timeline(rec)
    assert a[0] == 0 and a[20] == pytest.approx(1.0) and a[30] == pytest.approx(1.5)
    assert np.isnan(a[-1])  # after the angle's last sample (49/60 s)


def test_no_gait_is_a_clear_error():
    rec = Recording(np.zeros((5000, 1), np.float32), 1000.0, np.full(5000, 10.0), 1000.0, ("RF",), "s", "t")
    with pytest.raises(DataError, match="no gait cycles"):
        gait_labels(rec)


def test_nan_in_angle_drops_cycles_with_warning(analytic):
    rec = analytic(n_cycles=6, period=1000, fs=1000.0)
    rec.angle[2700:2710] = np.nan
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        lab = gait_labels(rec)
    assert any("NaN" in str(x.message) for x in w)
    assert lab.n_cycles == 5 and not lab.valid[2500:3500].any()
    assert lab.rejected["NaN in the angle"] == 1
