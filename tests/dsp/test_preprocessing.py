"""Parity of the C++ streaming chain with scipy, block-split invariance, and bad input."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from gaitcast import dsp


def random_sos(rng, sections):
    """Stable random SOS: poles inside the unit circle."""
    rows = []
    for _ in range(sections):
        r, th = rng.uniform(0.1, 0.95), rng.uniform(0, np.pi)
        a = [1.0, -2 * r * np.cos(th), r * r]
        b = rng.standard_normal(3)
        rows.append(np.r_[b, a])
    return np.array(rows)


def split_points(rng, n):
    cuts = np.sort(rng.integers(0, n + 1, size=rng.integers(0, 8)))
    return np.r_[0, cuts, n]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 700), channels=st.integers(1, 9),
       sections=st.integers(1, 6))
def test_cascade_equals_sosfilt_for_every_block_split(seed, n, channels, sections):
    rng = np.random.default_rng(seed)
    sos = random_sos(rng, sections)
    x = rng.standard_normal((n, channels)) * 10 ** rng.uniform(-3, 3)
    ref = signal.sosfilt(sos, x, axis=0) if n else np.zeros((0, channels))
    f = dsp.SosCascade(sos, channels)
    cuts = split_points(rng, n)
    out = np.vstack([f.process(np.ascontiguousarray(x[a:b])) for a, b in zip(cuts[:-1], cuts[1:])]
                    or [np.zeros((0, channels))])
    scale = np.max(np.abs(ref), initial=0.0) + 1e-300
    assert out.shape == ref.shape
    assert np.max(np.abs(out - ref), initial=0.0) <= 1e-9 * scale


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 3000), fs=st.sampled_from([1000.0, 1200.0, 2000.0]))
def test_chain_equals_scipy_reference_float64_and_float32(seed, n, fs):
    rng = np.random.default_rng(seed)
    design = dsp.design_chain(fs, harmonics=1) if fs > 1000 else _design_quiet(fs)
    x = rng.standard_normal((n, 8)) * 0.05
    mean, std = rng.uniform(0.01, 0.1, 8), rng.uniform(0.5, 2.0, 8)
    ref = (np.abs(signal.sosfilt(design.sos, x, axis=0)) - mean) / std
    pre = dsp.Preprocessor(design, 8, mean, std)
    cuts = split_points(rng, n)
    out = np.vstack([pre.process(np.ascontiguousarray(x[a:b])) for a, b in zip(cuts[:-1], cuts[1:])])
    assert np.max(np.abs(out - ref)) <= 1e-9 * np.max(np.abs(ref))
    out32 = dsp.Preprocessor(design, 8, mean, std).process(x.astype(np.float32))
    assert out32.dtype == np.float32
    ref32 = (np.abs(signal.sosfilt(design.sos, x.astype(np.float32).astype(np.float64), axis=0)) - mean) / std
    assert np.max(np.abs(out32 - ref32)) <= 1e-5 * np.max(np.abs(ref32))


def _design_quiet(fs):
    with pytest.warns(UserWarning, match="clamped"):
        return dsp.design_chain(fs)


def test_upper_edge_clamped_below_nyquist_and_reported():
    d = _design_quiet(1000.0)
    assert d.band == (20.0, 450.0)
    assert any("clamped to 450 Hz" in n for n in d.notes)
    assert dsp.design_chain(1200.0).band == (20.0, 500.0)


def test_design_roundtrips_as_data():
    d = dsp.design_chain(1200.0, notch_hz=60.0, harmonics=2)
    back = dsp.ChainDesign.from_dict(d.to_dict())
    np.testing.assert_array_equal(back.sos, d.sos)
    assert back.notch_hz == 60.0 and back.harmonics == 2
    # 4 band-pass sections + notches at 60, 120, 180 Hz
    assert d.sos.shape == (7, 6)


def test_design_has_the_documented_response():
    d = dsp.design_chain(1200.0)
    w, h = signal.sosfreqz(d.sos, worN=[5.0, 20.0, 150.0, 50.0, 500.0, 590.0], fs=1200.0)
    mag = 20 * np.log10(np.abs(h))
    assert mag[0] < -40             # motion artefact band rejected
    assert -4 < mag[1] < -2         # -3 dB at the lower edge
    assert abs(mag[2]) < 0.5        # pass band
    assert mag[3] < -30             # mains notch
    assert -4 < mag[4] < -2         # -3 dB at the upper edge


def test_non_finite_samples_are_repaired_flagged_and_counted():
    d = dsp.design_chain(1200.0)
    x = np.random.default_rng(0).standard_normal((100, 3))
    dirty = x.copy()
    dirty[10, 1] = np.nan
    dirty[11, 1] = np.inf
    dirty[50, 1] = -np.inf
    clean = x.copy()
    clean[10, 1] = clean[11, 1] = x[9, 1]
    clean[50, 1] = x[49, 1]
    p = dsp.Preprocessor(d, 3)
    y = p.process(dirty)
    assert np.all(np.isfinite(y))
    np.testing.assert_array_equal(y, dsp.Preprocessor(d, 3).process(clean))
    assert p.repaired_counts.tolist() == [0, 3, 0]
    assert p.repaired_flags.tolist() == [False, True, False]
    p.clear_flags()
    assert not p.repaired_flags.any()


def test_state_persists_and_reset_clears_it():
    d = dsp.design_chain(1200.0)
    x = np.random.default_rng(1).standard_normal((240, 2))
    p = dsp.Preprocessor(d, 2)
    first = p.process(x)
    second = p.process(x)
    assert not np.allclose(first, second)
    p.reset()
    np.testing.assert_array_equal(p.process(x), first)


def test_empty_block_is_fine():
    p = dsp.Preprocessor(dsp.design_chain(1200.0), 4)
    assert p.process(np.zeros((0, 4), np.float32)).shape == (0, 4)


@pytest.mark.parametrize("bad, exc, text", [
    (np.zeros((10, 3)), ValueError, "expected 4 channels"),
    (np.zeros(10), ValueError, "2-D array of shape (n, 4)"),
    (np.zeros((10, 4), dtype=np.int32), TypeError, "expected dtype float32 or float64"),
    (np.zeros((10, 4), dtype=np.float16), TypeError, "expected dtype float32 or float64"),
])
def test_bad_shapes_and_dtypes_name_the_expected_value(bad, exc, text):
    p = dsp.Preprocessor(dsp.design_chain(1200.0), 4)
    with pytest.raises(exc, match=text.replace("(", r"\(").replace(")", r"\)")):
        p.process(bad)


def test_bad_design_parameters_are_clear_errors():
    from gaitcast.errors import ConfigError
    with pytest.raises(ConfigError, match="even number"):
        dsp.design_chain(1200.0, order=5)
    with pytest.raises(ConfigError, match="positive"):
        dsp.design_chain(-1.0)
    with pytest.raises(ConfigError, match="band edges"):
        dsp.design_chain(1200.0, band=(300.0, 200.0))


def test_calibration_statistics_and_flat_channel_error():
    from gaitcast.errors import ConfigError
    d = dsp.design_chain(1200.0)
    rng = np.random.default_rng(3)
    raw = rng.standard_normal((24000, 2)) * [0.01, 0.1]
    mean, std = dsp.calibrate(raw, d)
    z = dsp.Preprocessor(d, 2, mean, std).process(raw)[600:]
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=1e-9)
    raw[:, 1] = 0.0
    with pytest.raises(ConfigError, match=r"channel\(s\) \[1\] are flat"):
        dsp.calibrate(raw, d)
