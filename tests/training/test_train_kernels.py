"""gaitcast.training._kernels: the C++ training kernels against torch, every vectorised path this CPU
can run (avx512, avx2, portable) against the generic loops and torch, and the path selection."""
import os
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import torch.nn.functional as F  # noqa: E402

from gaitcast.training import _kernels as K  # noqa: E402
from gaitcast.training.models import kernels  # noqa: E402

PATHS = kernels.supported_paths()


def _run(x, w, b, P, slope, g, path=None):
    N, T, Fi = x.shape
    Fo, _, k = w.shape
    J = (T - k + 1) // P
    out, arg = torch.empty(N, J, Fo, dtype=x.dtype), torch.empty(N, J, Fo, dtype=torch.uint8)
    K.conv_pool_forward(x.numpy(), w.numpy(), b.numpy(), out.numpy(), arg.numpy(), J, P, slope, path)
    dx, dw, db = torch.empty_like(x), torch.empty_like(w), torch.empty_like(b)
    K.conv_pool_backward(x.numpy(), w.numpy(), out.numpy(), arg.numpy(), g.numpy(), dx.numpy(), dw.numpy(),
                         db.numpy(), P, slope, path)
    return out, arg, dx, dw, db


def _reference(x, w, b, P, slope, g):
    x, w, b = (t.clone().requires_grad_(True) for t in (x, w, b))
    z = F.conv1d(x.transpose(1, 2), w, b)
    y, idx = F.max_pool1d(z, P, return_indices=True)
    y = y.transpose(1, 2)
    if slope is not None:
        y = F.leaky_relu(y, slope)
    (y * g).sum().backward()
    phase = (idx - torch.arange(idx.shape[-1]) * P).transpose(1, 2)
    return y.detach(), phase, x.grad, w.grad, b.grad


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("fi,k,T", [(1, 6, 1200), (16, 5, 239), (16, 5, 60)])  # the Table I layers (fast paths)
def test_float32_fast_paths_match_generic_and_torch(fi, k, T, path):
    gen = torch.Generator().manual_seed(fi)
    x = torch.randn(9, T, fi, generator=gen)
    w, b = torch.randn(16, fi, k, generator=gen) * 0.3, torch.randn(16, generator=gen)
    J = (T - k + 1) // 5
    g = torch.randn(9, J, 16, generator=gen)
    fast = _run(x, w, b, 5, 0.2, g, path)
    slow = _run(x, w, b, 5, 0.2, g, "generic")
    ref = _reference(x, w, b, 5, 0.2, g)
    assert torch.equal(fast[1], slow[1])
    for a, s, r in zip(fast, slow, ref):
        if a.dtype == torch.uint8:
            assert (a.long() == r).float().mean() > 0.999  # phases: only float near-ties may differ
            continue
        scale = float(r.abs().max())
        torch.testing.assert_close(a, s, rtol=0, atol=2e-6 * scale)
        torch.testing.assert_close(a, r, rtol=0, atol=2e-5 * scale)


def test_float64_generic_matches_torch_with_ragged_tail_and_no_activation():
    gen = torch.Generator().manual_seed(5)
    x = torch.randn(3, 50, 3, dtype=torch.float64, generator=gen)  # conv length 49 = 3 * 16 + 1: one pre-pool sample is dropped
    w, b = torch.randn(4, 3, 2, dtype=torch.float64, generator=gen), torch.randn(4, dtype=torch.float64, generator=gen)
    g = torch.randn(3, 16, 4, dtype=torch.float64, generator=gen)
    out, arg, dx, dw, db = _run(x, w, b, 3, None, g)
    ref = _reference(x, w, b, 3, None, g)
    assert torch.equal(arg.long(), ref[1])
    for a, r in zip((out, dx, dw, db), (ref[0], ref[2], ref[3], ref[4])):
        torch.testing.assert_close(a, r, rtol=1e-12, atol=1e-12)
    assert torch.all(dx[:, 49:] == 0)  # the sample no window reaches gets a zero gradient


@pytest.mark.parametrize("path", PATHS)
def test_kernels_are_deterministic(path):
    gen = torch.Generator().manual_seed(7)
    x, w, b = torch.randn(33, 239, 16, generator=gen), torch.randn(16, 16, 5, generator=gen), torch.randn(16)
    g = torch.randn(33, 47, 16, generator=gen)
    a, c = _run(x, w, b, 5, 0.2, g, path), _run(x, w, b, 5, 0.2, g, path)
    assert all(torch.equal(u, v) for u, v in zip(a, c))


@pytest.mark.parametrize("path", PATHS)
def test_max_propagates_nan_like_torch(path):
    x = torch.zeros(1, 10, 1)
    x[0, 3, 0] = float("nan")
    w, b = torch.ones(16, 1, 6), torch.zeros(16)
    out, *_ = _run(x, w, b, 5, 0.2, torch.ones(1, 1, 16), path)
    assert torch.isnan(out).all()


def test_bad_buffers_are_named():
    x = np.zeros((2, 20, 1), np.float32)
    w, b = np.zeros((16, 1, 6), np.float32), np.zeros(16, np.float32)
    out, arg = np.zeros((2, 3, 16), np.float32), np.zeros((2, 3, 16), np.uint8)
    K.conv_pool_forward(x, w, b, out, arg, 3, 5, 0.2)
    with pytest.raises(TypeError, match="bias must have dtype float32"):
        K.conv_pool_forward(x, w, b.astype(np.float64), out, arg, 3, 5, 0.2)
    with pytest.raises(ValueError, match=r"out must have shape \(2, 3, 16\), got \(2, 4, 16\)"):
        K.conv_pool_forward(x, w, b, np.zeros((2, 4, 16), np.float32), arg, 3, 5, 0.2)
    with pytest.raises(ValueError, match="x must be C-contiguous"):
        K.conv_pool_forward(np.zeros((2, 40, 1), np.float32)[:, ::2], w, b, out, arg, 3, 5, 0.2)
    with pytest.raises(ValueError, match="J pooled outputs need"):
        K.conv_pool_forward(x, w, b, np.zeros((2, 4, 16), np.float32), np.zeros((2, 4, 16), np.uint8), 4, 5, 0.2)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("C,dtype", [(16, torch.float32), (16, torch.float64), (3, torch.float64)])
def test_channels_last_bn_matches_batchnorm1d_with_running_stats(C, dtype, path):
    from gaitcast.training.models.layers import ChannelsLastBN

    if dtype == torch.float64 and path != PATHS[0]:
        pytest.skip("float64 runs the generic loops on every path")
    torch.manual_seed(C)
    fast, ref = ChannelsLastBN(C).to(dtype), torch.nn.BatchNorm1d(C).to(dtype)
    with torch.no_grad():
        fast.weight.uniform_(0.5, 1.5)
        fast.bias.uniform_(-1, 1)
    ref.load_state_dict(fast.state_dict())
    tol = dict(rtol=1e-4, atol=1e-4) if dtype == torch.float32 else dict(rtol=1e-10, atol=1e-10)
    for step in range(2):
        x = (torch.randn(6, 50, C, dtype=dtype) * 2 + 3).requires_grad_(True)  # offset: cancellation-prone
        g = torch.randn(6, 50, C, dtype=dtype)
        with kernels.use_path(path):
            y = fast(x)
            (y * g).sum().backward()
        dx = x.grad
        x.grad = None
        yr = ref(x.reshape(-1, C)).view(x.shape)
        (yr * g).sum().backward()
        torch.testing.assert_close(y, yr, **tol)
        torch.testing.assert_close(dx, x.grad, **tol)
    for name in ("weight", "bias"):
        torch.testing.assert_close(getattr(fast, name).grad, getattr(ref, name).grad, **tol)
    for name in ("running_mean", "running_var", "num_batches_tracked"):
        torch.testing.assert_close(getattr(fast, name), getattr(ref, name), **tol)
    fast.eval(), ref.eval()
    x = torch.randn(2, 7, C, dtype=dtype)
    torch.testing.assert_close(fast(x), ref(x.reshape(-1, C)).view(x.shape), **tol)


@pytest.mark.parametrize("path", PATHS)
def test_batch_norm_kernel_is_accurate_where_float_sums_are_not(path):
    gen = torch.Generator().manual_seed(11)
    x = torch.randn(200_000, 16, generator=gen) * 0.01 + 100.0  # mean >> std
    y = torch.empty_like(x)
    mean, invstd = torch.empty(16, dtype=torch.float64), torch.empty(16, dtype=torch.float64)
    K.batch_norm_forward(x.numpy(), torch.ones(16).numpy(), torch.zeros(16).numpy(), y.numpy(), mean.numpy(),
                         invstd.numpy(), 1e-5, path)
    xd = x.double()
    torch.testing.assert_close(mean, xd.mean(0), rtol=1e-12, atol=0)
    torch.testing.assert_close(invstd, (xd.var(0, unbiased=False) + 1e-5).rsqrt(), rtol=1e-6, atol=0)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("fo,k,J,slope", [(16, 5, 47, 0.2), (1, 6, 239, None), (16, 5, 3, None)])
def test_float32_up_conv_fast_paths_match_generic_and_torch(fo, k, J, slope, path):
    from gaitcast.training.models.layers import UpConvTranspose

    torch.manual_seed(fo + J)
    m = UpConvTranspose(16, fo, k, 5, slope)
    z = torch.randn(7, J, 16, requires_grad=True)
    with torch.no_grad():
        box = sum(F.pad(m.weight, (r, 4 - r)) for r in range(5)).contiguous()
    L = (J - 1) * 5 + box.shape[2]
    g = torch.randn(7, L, fo)
    results = []
    for p in (path, "generic"):
        out = torch.empty(7, L, fo)
        K.up_conv_forward(z.detach().numpy(), box.numpy(), m.bias.detach().numpy(), out.numpy(), 5, slope, p)
        dz, dbox, db = torch.empty(7, J, 16), torch.empty_like(box), torch.empty(fo)
        K.up_conv_backward(z.detach().numpy(), box.numpy(), out.numpy(), g.numpy(), dz.numpy(), dbox.numpy(),
                           db.numpy(), 5, slope, p)
        results.append((out, dz, db))
    up = F.interpolate(z.transpose(1, 2), scale_factor=5, mode="nearest")
    ref = F.conv_transpose1d(up, m.weight, m.bias).transpose(1, 2)
    if slope is not None:
        ref = F.leaky_relu(ref, slope)
    (ref * g).sum().backward()
    refs = (ref.detach(), z.grad, m.bias.grad)
    for fast, slow, r in zip(results[0], results[1], refs):
        scale = float(r.abs().max())
        torch.testing.assert_close(fast, slow, rtol=0, atol=2e-6 * scale)
        torch.testing.assert_close(fast, r, rtol=0, atol=2e-5 * scale)


@pytest.mark.parametrize("path", PATHS)
def test_fast_decoder_weight_gradient_matches_torch_in_float32(path):
    from gaitcast.training.models.layers import UpConvTranspose

    torch.manual_seed(4)
    for fo, k, J in ((16, 5, 47), (1, 6, 239)):
        m = UpConvTranspose(16, fo, k, 5, 0.2)
        z = torch.randn(6, J, 16)
        with kernels.use_path(path):
            y = m(z)
            g = torch.randn_like(y)
            (dw,) = torch.autograd.grad((y * g).sum(), (m.weight,))
        ref = F.leaky_relu(F.conv_transpose1d(F.interpolate(z.transpose(1, 2), scale_factor=5, mode="nearest"),
                                              m.weight, m.bias).transpose(1, 2), 0.2)
        (dr,) = torch.autograd.grad((ref * g).sum(), (m.weight,))
        torch.testing.assert_close(dw, dr, rtol=0, atol=2e-5 * float(dr.abs().max()))


def _in_subprocess(code: str, env_value: str | None):
    env = {k: v for k, v in os.environ.items() if k != "GAITCAST_TRAIN_KERNELS"}
    if env_value is not None:
        env["GAITCAST_TRAIN_KERNELS"] = env_value
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)


_REPORT = "from gaitcast.training.models import kernels; print(kernels.active_path())"


def test_default_path_is_the_cpus_best_and_portable_is_always_there():
    assert PATHS[-1] == "portable"
    assert set(PATHS) <= {"avx512", "avx2", "portable"}
    r = _in_subprocess(_REPORT, None)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == PATHS[0]
    assert _in_subprocess(_REPORT, "auto").stdout.strip() == PATHS[0]


@pytest.mark.parametrize("path", PATHS)
def test_environment_variable_forces_each_runnable_path(path):
    code = ("import torch; from gaitcast.training.models import kernels; from gaitcast.training.models.layers "
            "import ConvPool; ConvPool(1, 16, 6, 5, 0.2)(torch.randn(2, 60, 1)).sum().backward(); "
            "print(kernels.active_path())")
    r = _in_subprocess(code, path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == path


def test_forcing_a_path_this_cpu_cannot_run_is_a_clear_error():
    r = _in_subprocess(_REPORT, "avx3")
    assert r.returncode != 0 and "GAITCAST_TRAIN_KERNELS='avx3' is not a kernel path" in r.stderr
    missing = [p for p in ("avx512", "avx2") if p not in PATHS]
    if not missing:
        pytest.skip(f"this CPU ({kernels.cpu_model()}) runs every path, so none can be refused")
    r = _in_subprocess(_REPORT, missing[0])
    assert r.returncode != 0
    assert f"GAITCAST_TRAIN_KERNELS={missing[0]} cannot run on this CPU" in r.stderr
    assert "lacks" in r.stderr and "portable" in r.stderr
    with pytest.raises(ValueError, match="cannot run on this CPU"):
        with kernels.use_path(missing[0]):
            pass


def test_runtime_module_has_no_training_kernels():
    code = ("import sys, gaitcast._core as c; assert not hasattr(c, 'train'), 'train kernels in _core'; "
            "import gaitcast.runtime; assert 'gaitcast.training._kernels' not in sys.modules; print('ok')")
    r = _in_subprocess(code, None)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
