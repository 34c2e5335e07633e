"""Training-side mask slices / activation filter equal gaitcast.data.masks (the runtime's contract)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.data.masks import activation_filter as np_filter  # noqa: E402
from gaitcast.data.masks import mask_slice  # noqa: E402
from gaitcast.training.masking import activation_filter, mask_slices  # noqa: E402
from gaitcast.training.models.timing import TimingExport, TimingPredictor, circle_to_phases, phases_to_circle  # noqa: E402

phase = st.floats(0, 1, exclude_max=True, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(ps=st.lists(phase, min_size=1, max_size=6), pe=st.lists(phase, min_size=6, max_size=6),
       length=st.integers(1, 40), bins=st.sampled_from([2, 7, 100]))
def test_batched_mask_slices_equal_numpy_reference(ps, pe, length, bins):
    rng = np.random.default_rng(len(ps) * 1000 + length)
    masks = rng.random((2, bins, 3))
    ps = np.asarray(ps)
    pe = np.asarray(pe[: ps.size])
    pe[0] = ps[0]  # equal phases: a full cycle
    subj = np.arange(ps.size) % 2
    got = mask_slices(torch.from_numpy(masks), subj, ps, pe, length).numpy()
    ref = np.stack([mask_slice(masks[s], a, b, length).T for s, a, b in zip(subj, ps, pe)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6)


def test_activation_filter_equals_numpy():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4, 3, 50)).astype(np.float32)
    m = rng.random((4, 3, 50)).astype(np.float32)
    np.testing.assert_allclose(activation_filter(torch.from_numpy(x), torch.from_numpy(m)).numpy(),
                               np_filter(x, m), rtol=1e-6, atol=1e-6)


def test_phase_circle_roundtrip_and_wrap():
    ps = torch.tensor([0.0, 0.25, 0.999, 0.5])
    pe = torch.tensor([0.001, 0.75, 0.01, 0.5])
    back = circle_to_phases(phases_to_circle(ps, pe))
    torch.testing.assert_close(back[:, 0], ps, atol=1e-6, rtol=0)
    torch.testing.assert_close(back[:, 1], pe, atol=1e-6, rtol=0)
    # 0.999 and 0.001 are close on the circle
    c = phases_to_circle(torch.tensor([0.999]), torch.tensor([0.001]))
    assert torch.linalg.norm(c[0, :2] - c[0, 2:]) < 0.02


def test_timing_export_outputs_phases_in_unit_interval():
    t = TimingPredictor(3, 300).eval()
    out = TimingExport(t)(torch.randn(1, 3, 300) * 5)
    assert out.shape == (1, 2)
    assert bool(((out >= 0) & (out < 1)).all())


def test_training_slices_are_the_runtimes_bit_for_bit():
    """Train/serve parity: the training batch is the runtime's per-window code, not a re-derivation."""
    from gaitcast._core import runtime as rt
    rng = np.random.default_rng(3)
    masks = rng.random((3, 100, 4))
    ps, pe = rng.random(9), rng.random(9)
    subj = rng.integers(0, 3, 9)
    got = mask_slices(masks, subj, ps, pe, 1000).numpy()
    for b in range(9):
        np.testing.assert_array_equal(got[b], rt.mask_slice(masks[subj[b]], ps[b], pe[b], 1000).T)
    x = rng.standard_normal((9, 4, 1000)).astype(np.float32)
    filt = activation_filter(torch.from_numpy(x), torch.from_numpy(got)).numpy()
    for b in range(9):
        np.testing.assert_array_equal(filt[b], rt.activation_filter(x[b], got[b]))


def test_differentiable_filter_matches_and_bad_subject_is_refused():
    from gaitcast.training.masking import activation_filter_torch
    rng = np.random.default_rng(4)
    x = torch.from_numpy(rng.standard_normal((2, 3, 40)).astype(np.float32)).requires_grad_()
    m = torch.from_numpy(rng.random((2, 3, 40)).astype(np.float32))
    y = activation_filter(x, m)          # needs a gradient: the torch form
    y.sum().backward()
    assert x.grad is not None
    np.testing.assert_allclose(y.detach().numpy(), activation_filter_torch(x.detach(), m).numpy(), rtol=0, atol=0)
    np.testing.assert_allclose(y.detach().numpy(), activation_filter(x.detach(), m).numpy(), rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="subject index 5 outside 0..1"):
        mask_slices(rng.random((2, 10, 3)), [5], [0.1], [0.4], 20)
