"""MEMD (gaitcast.data.memd): exact reconstruction, recovery of known multichannel components,
the cross-check against PyPI's univariate EMD, and the masks it gives."""
import numpy as np
import pytest

from gaitcast.data import memd as M
from gaitcast.errors import DataError

FS = 1000.0
T = 6000
EDGE = 900  # 15 % each end left out of the error: sifting's end effects (mirrored extrema) live there


def components():
    """Three components at separated scales: a 70-110 Hz chirp, 16 Hz and 3 Hz sinusoids."""
    t = np.arange(T) / FS
    dur = T / FS
    c1 = np.sin(2 * np.pi * (70 * t + 20 * t ** 2 / dur))
    c2 = np.sin(2 * np.pi * 16 * t + 0.4)
    c3 = np.sin(2 * np.pi * 3 * t + 1.1)
    return np.stack([c1, c2, c3], axis=1)


# channel x component amplitudes: every channel mixes all three scales differently
MIX = np.array([[1.0, 0.8, 1.2], [0.5, 1.0, 0.7], [1.5, 0.6, 1.0]])


def rel_err(a, b):
    s = slice(EDGE, T - EDGE)
    return float(np.linalg.norm(a[s] - b[s]) / np.linalg.norm(b[s]))


@pytest.fixture(scope="module")
def decomposed():
    comps = components()
    x = comps @ MIX.T
    return comps, x, M.memd(x)


def test_imfs_and_residue_add_up_to_the_signal(decomposed):
    _, x, res = decomposed
    assert np.abs(res.imfs.sum(axis=0) + res.residue - x).max() < 1e-10


def test_each_imf_recovers_its_component_in_every_channel(decomposed):
    comps, _, res = decomposed
    assert res.imfs.shape[0] >= 3
    for j in range(3):
        true = comps[:, j:j + 1] * MIX[:, j]           # (T, 3): component j in every channel
        err = rel_err(res.imfs[j], true)
        assert err < 0.05, (j, err)                      # measured: 0.011, 0.016, 0.019
    # and the IMFs are aligned across channels: IMF 2 of channel 3 is the 16 Hz component, not another
    assert abs(M.mean_frequency(res.imfs[1], FS) - 16) < 1.0


def test_noise_assisted_memd_keeps_the_signal_exact_and_drops_the_noise_channels(decomposed):
    _, x, _ = decomposed
    res = M.memd(x[:3000], noise_channels=2, seed=1)
    assert res.imfs.shape[2] == 3
    assert np.abs(res.imfs.sum(axis=0) + res.residue - x[:3000]).max() < 1e-10


def test_one_channel_memd_agrees_with_pypi_emd():
    """Cross-check: on one channel, MEMD with two directions (+1, -1) is classic EMD; PyPI's EMD-signal
    (PyEMD) finds the same three components."""
    PyEMD = pytest.importorskip("PyEMD", reason="EMD-signal is a test dependency (requirements-dev.txt)")
    comps = components()
    x = comps @ MIX[0]
    ours = M.memd(x, directions=2)
    theirs = PyEMD.EMD()(x)
    for j in range(3):
        a, b = rel_err(ours.imfs[j][:, 0], comps[:, j] * MIX[0, j]), rel_err(theirs[j], comps[:, j] * MIX[0, j])
        assert a < 0.05 and b < 0.05, (j, a, b)
        assert rel_err(ours.imfs[j][:, 0], theirs[j]) < 0.01   # measured: 0.000, 0.000, 0.001


def test_directions_are_unit_and_spread():
    d = M.sphere_directions(64, 4)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.abs(d.mean(axis=0)).max() < 0.15        # no preferred direction
    # every point of the sphere has a direction within 60 degrees
    probe = np.random.default_rng(0).standard_normal((500, 4))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    assert (probe @ d.T).max(axis=1).min() > 0.5


def test_bad_input_is_named():
    with pytest.raises(DataError, match="NaN"):
        M.memd(np.array([0.0, 1.0, np.nan] * 10))
    with pytest.raises(DataError, match="T >= 8"):
        M.memd(np.zeros(3))


def test_memd_mask_is_a_unit_range_cycle_average_of_the_activation():
    """On a recording of the small synthetic default, the MEMD mask is (bins, C) in [0, 1] and, like the
    DT mask, peaks where the muscle is active (correlated with the DT mask over the cycle)."""
    import warnings

    from gaitcast.data.masks import subject_mask
    from gaitcast.data.synth import generate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=20, seed=0)
    recs = list(ds)
    mm = M.subject_memd_mask(recs, bins=50)
    dt = subject_mask(recs, bins=50)
    assert mm.shape == dt.shape == (50, len(recs[0].channels))
    assert mm.min() >= 0 and mm.max() <= 1 and np.allclose(mm.max(axis=0), 1)
    corr = [np.corrcoef(mm[:, c], dt[:, c])[0, 1] for c in range(mm.shape[1])]
    assert np.median(corr) > 0.5, corr
