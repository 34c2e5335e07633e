"""DeepLIFT (Shrikumar et al. 2017, rescale rule) for gaitcast's networks, written here.

Why not captum: captum's DeepLift overrides the gradients of nn.Module nonlinearities it knows
(nn.ReLU, nn.LeakyReLU, nn.MaxPool*d, ...) through module hooks; everything else gets the plain
gradient. In gaitcast's proposed model the max-pool and the LeakyReLU of both encoder blocks live
inside one fused C++ autograd function (models/layers.py, `_ConvPoolFn`), the plain reference
(models/plain.py) calls them as functionals (F.max_pool2d, F.leaky_relu), and the angle is a
product, mu * G + sigma, of two network outputs. captum would take gradients through all three, and
its attributions would not add up to the output difference (DeepLIFT's summation-to-delta).

So this module runs a *twin* of the network in eval mode, from the same parameters, on the stacked
batch [x; x0] (inputs, then references) and overrides the backward pass of each nonlinear step:
- elementwise LeakyReLU: the rescale rule, multiplier (f(z) - f(z0)) / (z - z0) (the gradient where
  |z - z0| < eps);
- non-overlapping max-pool: captum's DeepLIFT max-pool rule: the output difference split into
  (max(y, y0) - y0), routed to the input's arg-max, and (y - max(y, y0)), routed to the reference's
  arg-max, each divided by that position's input difference;
- the product mu * G: the exact two-factor split (Shapley values of a product):
  d(mu G) = (G + G0)/2 * d(mu) + (mu + mu0)/2 * d(G);
- everything else (spatial and temporal convolutions, eval-mode batch norm, linear layers, biases,
  the target scaling) is affine, where the gradient is the exact multiplier.
The twin runs in float64, so summation-to-delta holds to ~1e-9 relative (tests/training/
test_explain.py checks it on trained models and checks the twin's output against the model's).

The activation filter (switch C) multiplies the window by its mask slice / RMS(slice), with the
slice cut at the timing predictor's phases for that window; for attribution the slice is held fixed
(the filter is then a constant per-sample weight w), so contributions with respect to the raw
window are (x - x0) * w * multiplier, and the reference is filtered with the same w.
"""
from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

EPS = 1e-10


def _halves(t):
    n = t.shape[0] // 2
    return t[:n], t[n:]


class _Rescale(torch.autograd.Function):
    """LeakyReLU with DeepLIFT's rescale rule on [inputs; references]."""

    @staticmethod
    def forward(ctx, z, slope: float):
        y = F.leaky_relu(z, slope)
        ctx.save_for_backward(z, y)
        ctx.slope = slope
        return y

    @staticmethod
    def backward(ctx, g):
        z, y = ctx.saved_tensors
        zx, zr = _halves(z)
        yx, yr = _halves(y)
        dz = zx - zr
        grad = torch.where(zx > 0, torch.ones_like(zx), torch.full_like(zx, ctx.slope))
        m = torch.where(dz.abs() > EPS, (yx - yr) / torch.where(dz.abs() > EPS, dz, torch.ones_like(dz)), grad)
        gx, _ = _halves(g)
        return torch.cat([gx * m, torch.zeros_like(gx)]), None


class _MaxPool(torch.autograd.Function):
    """Max over non-overlapping groups of P along the last axis, with captum's DeepLIFT rule."""

    @staticmethod
    def forward(ctx, z, P: int):
        N, Fo, T = z.shape
        J = T // P
        grp = z[..., : J * P].reshape(N, Fo, J, P)
        y, arg = grp.max(dim=-1)
        ctx.save_for_backward(z, y, arg)
        ctx.P, ctx.J = P, J
        return y

    @staticmethod
    def backward(ctx, g):
        z, y, arg = ctx.saved_tensors
        P, J = ctx.P, ctx.J
        N2, Fo, T = z.shape
        zx, zr = _halves(z)
        yx, yr = _halves(y)
        ax, ar = _halves(arg)
        gx, _ = _halves(g)
        top = torch.maximum(yx, yr)
        routed = torch.zeros(N2 // 2, Fo, J, P, dtype=z.dtype)
        routed.scatter_add_(-1, ax.unsqueeze(-1), (gx * (top - yr)).unsqueeze(-1))
        routed.scatter_add_(-1, ar.unsqueeze(-1), (gx * (yx - top)).unsqueeze(-1))
        dz = (zx - zr)[..., : J * P].reshape(routed.shape)
        plain = torch.zeros_like(routed).scatter_(-1, ax.unsqueeze(-1), gx.unsqueeze(-1))
        m = torch.where(dz.abs() > EPS, routed / torch.where(dz.abs() > EPS, dz, torch.ones_like(dz)), plain)
        out = torch.zeros(N2 // 2, Fo, T, dtype=z.dtype)
        out[..., : J * P] = m.reshape(N2 // 2, Fo, J * P)
        return torch.cat([out, torch.zeros_like(out)]), None


class _Product(torch.autograd.Function):
    """a * b with the exact two-factor split of the difference."""

    @staticmethod
    def forward(ctx, a, b):
        ctx.save_for_backward(a, b)
        return a * b

    @staticmethod
    def backward(ctx, g):
        a, b = ctx.saved_tensors
        ax, ar = _halves(a)
        bx, br = _halves(b)
        gx, _ = _halves(g)
        z = torch.zeros_like(gx)
        return torch.cat([gx * 0.5 * (bx + br), z]), torch.cat([gx * 0.5 * (ax + ar), z])


def _conv_pool(block, h):
    """ConvPool (conv, max-pool, bias, LeakyReLU) on channels-first h (N, F_in, T)."""
    y = F.conv1d(h, block.weight)
    y = _MaxPool.apply(y, block.pool) + block.bias[None, :, None]
    return _Rescale.apply(y, block.slope) if block.slope is not None else y


def _bn(bn, h):
    return F.batch_norm(h, bn.running_mean, bn.running_var, bn.weight, bn.bias, False, 0.0, bn.eps)


def _encoder(enc, x):
    B, C, L = x.shape
    h = enc.spatial(x).reshape(B * C, 1, L)
    h = _bn(enc.bn1, _conv_pool(enc.block1, h))
    h = _bn(enc.bn2, _conv_pool(enc.block2, h))
    return h.permute(0, 2, 1).reshape(B, -1)      # the fast layers' (channel, time, filter) order


def _mlp(seq, h):
    for layer in seq:
        if isinstance(layer, nn.LeakyReLU):
            h = _Rescale.apply(h, layer.negative_slope)
        elif isinstance(layer, nn.Linear):
            h = layer(h)
        else:
            raise TypeError(f"DeepLIFT twin: unsupported head layer {type(layer).__name__}")
    return h


def twin_angle(model, x):
    """The predicted angle (N,) in degrees of a GaitModel (any variant; the stcnn baseline too, which
    has the same encoder and an angle head) through the DeepLIFT twin. x: [inputs; references]."""
    h = _encoder(model.encoder, x)
    m, s = model.target_mean, model.target_std
    if getattr(model, "decouple", False):
        g = _mlp(model.pattern_head, h)[:, 0] * s[0] + m[0]
        amp = _mlp(model.amplitude_head, h)
        mu = amp[:, 0] * s[1] + m[1]
        sg = amp[:, 1] * s[2] + m[2]
        return _Product.apply(mu, g) + sg
    return _mlp(model.angle_head, h)[:, 0] * s[0] + m[0]


def supports(model) -> bool:
    return hasattr(model, "encoder") and hasattr(model.encoder, "block1") and (
        hasattr(model, "pattern_head") or hasattr(model, "angle_head"))


def prepare(model):
    """A float64 eval-mode copy of the model for the twin."""
    if not supports(model):
        raise TypeError(f"DeepLIFT is implemented for the proposed model and the stcnn baseline (Table I "
                        f"encoder + heads), not {type(model).__name__}")
    return copy.deepcopy(model).double().eval()


def attribute(model64, x, reference, weight=None, batch: int = 64):
    """DeepLIFT contributions (N, C, L) of every input sample to the predicted angle, with the
    angles f(x) (N,) and f(reference) (N,). x (N, C, L); reference (C, L) or (N, C, L); weight:
    None, or the activation filter's (N, C, L) per-sample weights (the model input is x * weight and
    the reference's is reference * weight). sum(contributions) == f(x) - f(reference)."""
    x = torch.as_tensor(np.asarray(x), dtype=torch.float64)
    ref = torch.as_tensor(np.asarray(reference), dtype=torch.float64)
    if ref.dim() == 2:
        ref = ref.expand_as(x)
    w = None if weight is None else torch.as_tensor(np.asarray(weight), dtype=torch.float64)
    contrib, fx, fr = [], [], []
    for i in range(0, x.shape[0], batch):
        xi, ri = x[i:i + batch], ref[i:i + batch]
        if w is not None:
            xi, ri = xi * w[i:i + batch], ri * w[i:i + batch]
        z = torch.cat([xi, ri]).requires_grad_(True)
        y = twin_angle(model64, z)
        yx, yr = _halves(y)
        (grad,) = torch.autograd.grad(yx.sum(), z)
        c = (xi - ri) * grad[: xi.shape[0]]          # contributions of the (filtered) model input
        contrib.append(c.detach())                    # == (x - x0) * w * multiplier w.r.t. the raw window
        fx.append(yx.detach())
        fr.append(yr.detach())
    return torch.cat(contrib).numpy(), torch.cat(fx).numpy(), torch.cat(fr).numpy()
