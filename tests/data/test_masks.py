import numpy as np
import pytest

from gaitcast.data import activation_filter, detect_activation, mask_slice, principal_mask, subject_mask
from gaitcast.errors import ConfigError


def reference_mask_slice(mask, ps, pe, length):
    """The contract's algorithm, written as a plain loop (what the C++ runtime implements)."""
    bins, C = mask.shape
    span = (pe - ps) % 1.0
    if span < 1e-6:
        span = 1.0
    out = np.zeros((length, C))
    for i in range(length):
        p = (ps + span * i / (length - 1)) % 1.0
        x = p * bins - 0.5
        k0 = int(np.floor(x))
        w = x - k0
        k0 %= bins
        k1 = (k0 + 1) % bins
        out[i] = (1 - w) * mask[k0] + w * mask[k1]
    return out.astype(np.float32)


@pytest.mark.parametrize("ps,pe", [(0.1, 0.8), (0.9, 0.3), (0.5, 0.5), (0.0, 0.999), (0.995, 0.001)])
def test_mask_slice_matches_the_reference_loop(ps, pe):
    m = np.random.default_rng(3).uniform(size=(100, 4))
    np.testing.assert_array_equal(mask_slice(m, ps, pe, 257), reference_mask_slice(m, ps, pe, 257))


def test_mask_slice_wraps_and_hits_bin_centres():
    m = np.zeros((100, 1))
    m[99, 0] = 1.0
    s = mask_slice(m, 0.995, 0.005, 3)  # start on bin 99's centre, wrap, end between 0 and 1
    assert s[0, 0] == pytest.approx(1.0) and s[1, 0] == pytest.approx(0.5)


def test_detect_activation_finds_bursts_and_flips_short_states():
    fs = 1000.0
    rng = np.random.default_rng(0)
    x = np.abs(rng.normal(0, 0.01, (3000, 1)))
    x[1000:1500] = 1.0          # a 500 ms burst
    x[1200:1210] = 0.0          # a 10 ms gap inside it: flipped back to active
    x[2500:2510] = 1.0          # a 10 ms blip: flipped to inactive
    a = detect_activation(x, fs, "mean")
    assert a[1000:1500].all() and not a[:990].any() and not a[2400:].any()


def test_principal_mask_shape_range_and_values():
    n, T = 10 * 1000, 1000
    act = np.zeros((n + 1, 2), bool)
    ph = (np.arange(n + 1) % T) / T
    act[:, 0] = ph < 0.3
    act[:, 1] = True
    m = principal_mask(act, np.arange(0, n + 1, T))
    assert m.shape == (100, 2) and m.min() >= 0 and m.max() <= 1
    np.testing.assert_allclose(m[:30, 0], 1.0)
    np.testing.assert_allclose(m[30:, 0], 0.0)
    np.testing.assert_allclose(m[:, 1], 1.0)


def test_activation_filter_formula():
    x = np.ones((2, 10), np.float32)
    m = np.full((2, 10), 0.5, np.float32)
    np.testing.assert_allclose(activation_filter(x, m), 0.5 / (0.5 + 1e-6), rtol=1e-6)


def test_threshold_names():
    with pytest.raises(ConfigError, match="threshold"):
        detect_activation(np.ones((10, 1)), 1000.0, "median")


def test_subject_mask_on_synthetic_has_structure(small_synth):
    m = subject_mask(small_synth.select(subjects="S01"))
    assert m.shape == (100, 8) and 0 <= m.min() and m.max() <= 1
    # Gait modulates activity: most muscles' masks vary strongly over the cycle (weak channels
    # can sit near 1: noise and cross-talk reach the mean threshold, as in real recordings).
    assert ((m.max(axis=0) - m.min(axis=0)) > 0.3).sum() >= 5


def test_cycles_shorter_than_bins_are_an_error():
    from gaitcast.errors import DataError

    act = np.ones((201, 1), bool)
    with pytest.raises(DataError, match="shorter than 100 samples"):
        principal_mask(act, np.arange(0, 201, 50))


def test_synthetic_mask_follows_the_reference_envelopes(small_synth):
    """The mask is grounded: it correlates with the measured envelope of each muscle, moved onto the
    flexion-peak-based cycle and shifted by the electromechanical delay."""
    from gaitcast.data.synth import _tables

    _, knee, env = _tables()
    peak = np.argmax(knee) / knee.size
    for s in small_synth.subjects():
        recs = small_synth.select(subjects=[s]).recordings
        m = subject_mask(recs)
        lead = recs[0].meta["emd_s"] / recs[0].meta["stride_s_mean"]
        ph = ((np.arange(100) + 0.5) / 100 + peak + lead) % 1
        corr = [np.corrcoef(m[:, c], np.interp(ph * env[ch].size, np.arange(env[ch].size + 1),
                                               np.append(env[ch], env[ch][0])))[0, 1]
                for c, ch in enumerate(recs[0].channels)]
        assert np.median(corr) > 0.5 and min(corr) > 0.25, (s, np.round(corr, 2))


def test_uci_masks_are_not_trivial(shared_data):
    from gaitcast.data import load_dataset

    ds = load_dataset(shared_data / "uci-lower-limb" / "A_TXT" / "3Amar.txt")
    m = subject_mask(ds.recordings)
    assert m.shape == (100, 4) and 0 <= m.min() and m.max() <= 1
    assert (m.max(axis=0) - m.min(axis=0)).max() > 0.3  # gait-phase dependent activity somewhere
