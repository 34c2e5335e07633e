"""Fast building blocks of the Table I encoder/decoder for CPU training.

Why: a straightforward nn.Conv2d/MaxPool2d stack spends most of its time in max_pool2d_with_indices
and in 1-input-channel convolutions. Here each temporal conv + non-overlapping max-pool (+ bias +
LeakyReLU), each upsample + transposed conv (+ bias + LeakyReLU) and each training-mode batch norm
is one C++ pass forward and one backward (gaitcast.training._kernels, cpp/train_kernels/), called
from custom autograd functions. Tensors are channels-last (N, T, F) with the electrodes folded into
N, so batch norm is over the last dimension and every reshape is free.

Each layer keeps its weights in the layout of the equivalent torch layer (Conv1d/ConvTranspose1d), so
`plain.py`'s nn.Conv2d reference can be copied in and compared output for output.
"""
from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.kernels import K as _kernels
from gaitcast.training.models.kernels import keep_freed_memory, path_arg


class SpatialConv(nn.Module):
    """Channel mixing across electrodes: (B, C, L) -> (B, C', L), one (C', C) matrix product."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels))
        self.bias = nn.Parameter(torch.empty(out_channels))
        bound = 1.0 / math.sqrt(in_channels)  # nn.Conv2d's default init for fan_in = in_channels
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x):  # (B, C, L) -> (B, C', L)
        return torch.matmul(self.weight, x) + self.bias[:, None]


class _ConvPoolFn(torch.autograd.Function):
    """Fused conv + max-pool + bias + LeakyReLU in one C++ pass (gaitcast.training._kernels): each pooled
    output's P phases are accumulated in registers, so the P-times larger pre-pool tensor never
    exists; the max's phase is saved (one byte per output) and backward routes the gradient through
    it without recomputing the conv."""

    @staticmethod
    def forward(ctx, x, w, bias, P: int, J: int, slope):
        N, T, Fi = x.shape
        Fo = w.shape[0]
        out = x.new_empty(N, J, Fo)
        arg = torch.empty(N, J, Fo, dtype=torch.uint8)
        _kernels.conv_pool_forward(x.numpy(), w.detach().numpy(), bias.detach().numpy(), out.numpy(),
                                   arg.numpy(), J, P, slope, path_arg())
        ctx.save_for_backward(x, w, out, arg)
        ctx.P, ctx.slope = P, slope
        return out

    @staticmethod
    def backward(ctx, g):
        x, w, out, arg = ctx.saved_tensors
        g = g.contiguous()
        dx = torch.empty_like(x) if ctx.needs_input_grad[0] else None
        dw, db = torch.empty_like(w), torch.empty(w.shape[0], dtype=w.dtype)
        _kernels.conv_pool_backward(x.numpy(), w.detach().numpy(), out.numpy(), arg.numpy(), g.numpy(),
                                    None if dx is None else dx.numpy(), dw.numpy(), db.numpy(), ctx.P,
                                    ctx.slope, path_arg())
        return dx, dw, db, None, None, None


class ConvPool(nn.Module):
    """Temporal conv (kernel K, no padding) followed by max-pool (kernel = stride = P), channels-last,
    and LeakyReLU(slope) when `slope` is given (fused: applied per cache-sized chunk).

    (N, T, F_in) -> (N, floor((T - K + 1) / P), F_out). Weight layout = nn.Conv1d: (F_out, F_in, K).
    """

    def __init__(self, in_features: int, out_features: int, kernel: int, pool: int,
                 slope: float | None = None):
        super().__init__()
        self.kernel, self.pool, self.slope = kernel, pool, slope
        self.weight = nn.Parameter(torch.empty(out_features, in_features, kernel))
        self.bias = nn.Parameter(torch.empty(out_features))
        bound = 1.0 / math.sqrt(in_features * kernel)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def out_length(self, T: int) -> int:
        return (T - self.kernel + 1) // self.pool

    def polyphase_weight(self):
        """(F_in * M, P * F_out), M = P + K - 1: [(i, m), (r, o)] = w[o, i, m - r] (0 outside the kernel)."""
        P, K = self.pool, self.kernel
        phases = torch.stack([F.pad(self.weight, (r, P - 1 - r)) for r in range(P)])  # (P, O, I, M)
        return phases.permute(2, 3, 0, 1).reshape(self.weight.shape[1] * (P + K - 1), -1)

    def forward(self, x):  # (N, T, F_in) -> (N, J, F_out)
        N, T, Fi = x.shape
        P, K = self.pool, self.kernel
        J = self.out_length(T)
        if torch.jit.is_tracing() or torch.onnx.is_in_onnx_export():
            # export path: plain ops (ONNX has no custom autograd functions), as one polyphase GEMM
            M = P + K - 1
            win = x[:, : (J - 1) * P + M].unfold(1, M, P).reshape(N * J, Fi * M)
            z = (win @ self.polyphase_weight()).view(N * J, P, -1)        # (N*J, P, F_out)
            y = (z.amax(dim=1) + self.bias).view(N, J, -1)
            return F.leaky_relu(y, self.slope) if self.slope is not None else y
        if J < 1:
            raise ValueError(f"ConvPool: input of {T} samples is shorter than kernel {K} + pool {P} - 1")
        if self.training and torch.is_grad_enabled():
            keep_freed_memory()
        return _ConvPoolFn.apply(x.contiguous(), self.weight, self.bias, P, J, self.slope)


class _UpConvFn(torch.autograd.Function):
    """Stride-S transposed conv with the box-summed kernel (+ bias, + LeakyReLU) in one C++ pass each
    way (gaitcast.training._kernels); LeakyReLU's backward reads the sign of its output."""

    @staticmethod
    def forward(ctx, z, box, bias, S: int, slope):
        N, J, Fi = z.shape
        Fo, M = box.shape[1], box.shape[2]
        out = z.new_empty(N, (J - 1) * S + M, Fo)
        _kernels.up_conv_forward(z.numpy(), box.detach().numpy(), bias.detach().numpy(), out.numpy(), S, slope,
                                 path_arg())
        ctx.save_for_backward(z, box, out)
        ctx.S, ctx.slope = S, slope
        return out

    @staticmethod
    def backward(ctx, g):
        z, box, out = ctx.saved_tensors
        dz = torch.empty_like(z) if ctx.needs_input_grad[0] else None
        dbox, db = torch.empty_like(box), torch.empty(box.shape[1], dtype=box.dtype)
        _kernels.up_conv_backward(z.numpy(), box.detach().numpy(), out.numpy(), g.contiguous().numpy(),
                                  None if dz is None else dz.numpy(), dbox.numpy(), db.numpy(), ctx.S, ctx.slope,
                                  path_arg())
        return dz, dbox, db, None, None


class UpConvTranspose(nn.Module):
    """Nearest upsampling by S, then transposed conv (kernel K), channels-last, and LeakyReLU(slope)
    when `slope` is given (fused into the chunk loop).

    (N, J, F_in) -> (N, J*S + K - 1, F_out). Weight layout = nn.ConvTranspose1d: (F_in, F_out, K).
    Equivalent single op: transposed conv with stride S and the kernel box-summed over S taps.
    """

    def __init__(self, in_features: int, out_features: int, kernel: int, scale: int,
                 slope: float | None = None):
        super().__init__()
        self.kernel, self.scale, self.slope = kernel, scale, slope
        self.weight = nn.Parameter(torch.empty(in_features, out_features, kernel))
        self.bias = nn.Parameter(torch.empty(out_features))
        bound = 1.0 / math.sqrt(out_features * kernel)  # nn.ConvTranspose1d's fan_in convention
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, z):  # (N, J, F_in) -> (N, J*S + K - 1, F_out)
        S = self.scale
        box = sum(F.pad(self.weight, (r, S - 1 - r)) for r in range(S))   # (F_in, F_out, S + K - 1)
        return _UpConvFn.apply(z.contiguous(), box.contiguous(), self.bias, S, self.slope)


class _BatchNormFn(torch.autograd.Function):
    """Training-mode batch norm over the rows of (R, C) in C++ (one pass for the statistics, one to
    normalise; two passes backward). Also returns the batch mean and biased variance (no gradient)."""

    @staticmethod
    def forward(ctx, x, weight, bias, eps: float):
        C = x.shape[1]
        y = torch.empty_like(x)
        mean, invstd = torch.empty(C, dtype=torch.float64), torch.empty(C, dtype=torch.float64)
        _kernels.batch_norm_forward(x.numpy(), weight.detach().numpy(), bias.detach().numpy(), y.numpy(),
                                    mean.numpy(), invstd.numpy(), eps, path_arg())
        ctx.save_for_backward(x, weight, mean, invstd)
        var = invstd.pow(-2).sub_(eps)
        ctx.mark_non_differentiable(mean, var)
        return y, mean, var

    @staticmethod
    def backward(ctx, gy, _gm, _gv):
        x, weight, mean, invstd = ctx.saved_tensors
        dx = torch.empty_like(x) if ctx.needs_input_grad[0] else None
        dw, db = torch.empty_like(weight), torch.empty_like(weight)
        _kernels.batch_norm_backward(x.numpy(), gy.contiguous().numpy(), weight.detach().numpy(), mean.numpy(),
                                     invstd.numpy(), None if dx is None else dx.numpy(), dw.numpy(), db.numpy(),
                                     path_arg())
        return dx, dw, db, None


class ChannelsLastBN(nn.BatchNorm1d):
    """BatchNorm over the last dimension of an (..., F) tensor (statistics over everything else).
    Batch statistics (training) run in C++ (_BatchNormFn); running statistics are updated as
    nn.BatchNorm1d does; evaluation and export use torch's own op."""

    def forward(self, x):
        x2 = x.reshape(-1, x.shape[-1])
        use_batch = self.training or not self.track_running_stats
        if (not use_batch or not self.affine or x2.shape[0] < 2 or x.dtype not in (torch.float32, torch.float64)
                or torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()):
            return super().forward(x2).view(x.shape)
        y, mean, var = _BatchNormFn.apply(x2.contiguous(), self.weight, self.bias, self.eps)
        if self.training and self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                m = (1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum)
                n = x2.shape[0]
                self.running_mean.mul_(1 - m).add_(mean.to(self.running_mean.dtype), alpha=m)
                self.running_var.mul_(1 - m).add_((var * (n / (n - 1))).to(self.running_var.dtype), alpha=m)
        return y.view(x.shape)


def mlp(in_features: int, hidden: tuple[int, ...], out_features: int, slope: float = 0.2) -> nn.Sequential:
    """Fully connected head: in -> hidden... -> out, LeakyReLU between layers (Table I heads)."""
    layers, f = [], in_features
    for h in hidden:
        layers += [nn.Linear(f, h), nn.LeakyReLU(slope)]
        f = h
    layers.append(nn.Linear(f, out_features))
    return nn.Sequential(*layers)
