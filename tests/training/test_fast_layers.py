"""The fast polyphase layers compute what the straightforward torch layers compute."""
import pytest

torch = pytest.importorskip("torch")
import torch.nn.functional as F  # noqa: E402

import gaitcast  # noqa: E402,F401
from gaitcast.training.models import kernels  # noqa: E402
from gaitcast.training.models.layers import ConvPool, UpConvTranspose  # noqa: E402
from gaitcast.training.models.plain import PlainGaitModel, copy_into_fast  # noqa: E402
from gaitcast.training.models.proposed import GaitModel  # noqa: E402


@pytest.mark.parametrize("fi,fo,k,p,T,slope", [(1, 16, 6, 5, 120, 0.2), (16, 16, 5, 5, 59, 0.2),
                                              (3, 4, 2, 3, 50, None)])
def test_convpool_equals_conv1d_maxpool_outputs_and_gradients(fi, fo, k, p, T, slope):
    torch.manual_seed(0)
    m = ConvPool(fi, fo, k, p, slope).double()
    x = torch.randn(7, T, fi, dtype=torch.float64, requires_grad=True)
    y = m(x)
    ref = F.max_pool1d(F.conv1d(x.transpose(1, 2), m.weight, m.bias), p).transpose(1, 2)
    if slope is not None:
        ref = F.leaky_relu(ref, slope)
    assert y.shape == ref.shape
    torch.testing.assert_close(y, ref, rtol=0, atol=1e-12)
    g = torch.randn_like(y)
    grads = torch.autograd.grad((y * g).sum(), (x, m.weight, m.bias))
    refs = torch.autograd.grad((ref * g).sum(), (x, m.weight, m.bias))
    for a, b in zip(grads, refs):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("fi,fo,k,s,J,slope", [(16, 16, 5, 5, 11, 0.2), (16, 1, 6, 5, 59, None),
                                              (2, 3, 7, 2, 9, 0.2)])
def test_upconvtranspose_equals_upsample_convtranspose(fi, fo, k, s, J, slope):
    torch.manual_seed(1)
    m = UpConvTranspose(fi, fo, k, s, slope).double()
    z = torch.randn(5, J, fi, dtype=torch.float64, requires_grad=True)
    y = m(z)
    up = F.interpolate(z.transpose(1, 2), scale_factor=s, mode="nearest")
    ref = F.conv_transpose1d(up, m.weight, m.bias).transpose(1, 2)
    if slope is not None:
        ref = F.leaky_relu(ref, slope)
    torch.testing.assert_close(y, ref, rtol=0, atol=1e-12)
    g = torch.randn_like(y)
    a = torch.autograd.grad((y * g).sum(), (z, m.weight, m.bias))
    b = torch.autograd.grad((ref * g).sum(), (z, m.weight, m.bias))
    for u, v in zip(a, b):
        torch.testing.assert_close(u, v, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("path", kernels.supported_paths())  # every kernel path this CPU can run
@pytest.mark.parametrize("C,L", [(8, 1200), (3, 300)])
def test_fast_model_matches_plain_conv2d_model(C, L, path):
    torch.manual_seed(2)
    plain, fast = PlainGaitModel(C, L), GaitModel(C, L)
    copy_into_fast(plain, fast)
    x = torch.randn(6, C, L)
    a = plain(x)
    with kernels.use_path(path):
        b = fast(x)  # train mode: batch statistics
    for k in ("pattern", "amplitude", "mask"):
        torch.testing.assert_close(b[k], a[k], rtol=1e-4, atol=1e-4)


def test_fast_model_gradients_match_plain_in_float64():
    torch.manual_seed(3)
    C, L = 3, 300
    plain, fast = PlainGaitModel(C, L).double(), GaitModel(C, L).double()
    copy_into_fast(plain, fast)
    x = torch.randn(4, C, L, dtype=torch.float64)
    target = torch.rand(4, C, L, dtype=torch.float64)
    for m in (plain, fast):
        o = m(x)
        (o["pattern"].square().sum() + o["amplitude"].square().sum() + (o["mask"] - target).square().sum()).backward()
    pe, fe = plain.encoder, fast.encoder
    pairs = [(pe.spatial.weight.grad[:, 0, :, 0], fe.spatial.weight.grad),
             (pe.conv1.weight.grad[:, :, 0, :], fe.block1.weight.grad),
             (pe.conv2.weight.grad[:, :, 0, :], fe.block2.weight.grad),
             (plain.decoder.convt1.weight.grad[:, :, 0, :], fast.decoder.up1.weight.grad),
             (plain.decoder.convt2.weight.grad[:, :, 0, :], fast.decoder.up2.weight.grad),
             (plain.pattern_head[2].weight.grad, fast.pattern_head[2].weight.grad)]
    for a, b in pairs:
        torch.testing.assert_close(b, a, rtol=1e-9, atol=1e-9)
