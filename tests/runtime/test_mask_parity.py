"""The runtime's mask slice and activation filter are the training side's (gaitcast.data.masks)."""
import numpy as np
from hypothesis import given, settings, strategies as st

from gaitcast import _core
from gaitcast.data import masks


@settings(max_examples=150, deadline=None)
@given(bins=st.integers(2, 120), C=st.integers(1, 8), length=st.integers(1, 300),
       ps=st.floats(-2.0, 3.0, allow_nan=False), pe=st.floats(-2.0, 3.0, allow_nan=False),
       same=st.booleans(), seed=st.integers(0, 2**31 - 1))
def test_cpp_mask_slice_equals_training_side(bins, C, length, ps, pe, same, seed):
    mask = np.random.default_rng(seed).random((bins, C))
    if same:
        pe = ps  # equal phases: the whole cycle
    got = _core.runtime.mask_slice(mask, ps, pe, length)
    ref = masks.mask_slice(mask, ps, pe, length)
    assert got.dtype == np.float32 and got.shape == (length, C)
    np.testing.assert_array_equal(got, ref)


def test_cpp_mask_slice_wraps_exactly_like_training_side_near_the_boundary():
    mask = np.random.default_rng(0).random((100, 8))
    for ps, pe in [(0.999, 0.001), (0.0, 1.0 - 1e-9), (0.5, 0.5 + 5e-7), (0.25, 0.2499999)]:
        np.testing.assert_array_equal(_core.runtime.mask_slice(mask, ps, pe, 1200), masks.mask_slice(mask, ps, pe, 1200))


def test_cpp_activation_filter_equals_training_side():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.standard_normal((8, 1200)).astype(np.float32)
        m = masks.mask_slice(rng.random((100, 8)), rng.random(), rng.random(), 1200).T.copy()
        np.testing.assert_allclose(_core.runtime.activation_filter(x, m), masks.activation_filter(x, m), rtol=2e-7, atol=1e-7)
