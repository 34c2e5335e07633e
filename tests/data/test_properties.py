"""Property tests (hypothesis) for the label, window and mask-slice invariants."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitcast.data import WindowSpec, decouple, detect_gait_cycles, mask_slice, window_starts


@settings(max_examples=25, deadline=None)
@given(period=st.integers(700, 1800), mu=st.floats(10, 40), sigma=st.floats(10, 50),
       cycles=st.integers(3, 8))
def test_cosine_gait_is_decoupled_exactly(period, mu, sigma, cycles):
    fs = 1000.0
    n = (cycles + 1) * period
    i = np.arange(n)
    a = sigma + mu * np.cos(2 * np.pi * (i - period // 2) / period)
    b = detect_gait_cycles(a, fs)
    np.testing.assert_array_equal(b, period // 2 + np.arange(cycles + 1) * period)
    lab = decouple(a, b, fs)
    v = lab.valid
    # The valley is sampled exactly only for even periods; mu/sigma are exact to that sampling.
    valley = a[period // 2: period // 2 + period].min()
    np.testing.assert_allclose(lab.mu[v], (sigma + mu - valley) / 2, atol=1e-9)
    np.testing.assert_allclose(lab.sigma[v], (sigma + mu + valley) / 2, atol=1e-9)
    assert np.nanmin(lab.pattern) >= -1 - 1e-12 and np.nanmax(lab.pattern) <= 1 + 1e-12
    assert np.all((lab.phase[v] >= 0) & (lab.phase[v] < 1))


@settings(max_examples=50, deadline=None)
@given(n=st.integers(0, 5000), fs=st.sampled_from([100.0, 1000.0, 1200.0]),
       w=st.floats(0.1, 1.5), stride=st.floats(0.01, 0.2), h=st.floats(0, 0.2))
def test_window_starts_invariants(n, fs, w, stride, h):
    spec = WindowSpec(w, stride, h)
    L, S, H = spec.samples(fs)
    s = window_starts(n, fs, spec)
    if s.size:
        assert s[0] == 0 and np.all(np.diff(s) == S)
        assert s[-1] + L - 1 + H <= n - 1 and s[-1] + S + L - 1 + H > n - 1


@settings(max_examples=60, deadline=None)
@given(ps=st.floats(0, 0.999999), pe=st.floats(0, 0.999999), length=st.integers(2, 400),
       seed=st.integers(0, 2**16))
def test_mask_slice_bounds_and_endpoints(ps, pe, length, seed):
    m = np.random.default_rng(seed).uniform(size=(100, 3))
    s = mask_slice(m, ps, pe, length)
    assert s.shape == (length, 3) and s.dtype == np.float32
    assert s.min() >= m.min() - 1e-6 and s.max() <= m.max() + 1e-6  # interpolation never overshoots
    # The first sample is the mask interpolated at phase_start.
    np.testing.assert_allclose(s[0], mask_slice(m, ps, ps + 0.5, 2)[0], atol=1e-6)
