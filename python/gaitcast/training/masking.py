"""Training-side activation masking: batched mask slices and the activation filter.

Both run the C++ runtime's own per-window code (`gaitcast._core.runtime.mask_slices` /
`activation_filter_batch`: ActivationMask::slice_channels_first and activation_filter), so the
model input in training is the one the runtime builds online, bit for bit. Each window gets its own
subject mask and (randomly perturbed) phases. The torch forms below remain for tensors that need a
gradient; the tests prove both equal to gaitcast.data.masks.mask_slice.
"""
from __future__ import annotations

import numpy as np
import torch

from gaitcast._core import runtime as _rt


def _np(a, dtype):
    if isinstance(a, torch.Tensor):
        a = a.detach().cpu().numpy()
    return np.ascontiguousarray(a, dtype=dtype)


def mask_slices(masks, subject, phase_start, phase_end, length: int):
    """Mask slices (B, C, L) float32.

    masks (S, bins, C) per-subject principal masks; subject (B,) int index into masks;
    phase_start, phase_end (B,) phases (float64 arithmetic, as the numpy reference).
    """
    out = _rt.mask_slices(_np(masks, np.float64), _np(subject, np.int64), _np(phase_start, np.float64),
                          _np(phase_end, np.float64), int(length))
    return torch.from_numpy(out)


def activation_filter(x, m):
    """filtered = x * m / (sqrt(mean(m**2)) + 1e-6), mean per window over its C*L elements."""
    if (x.requires_grad or m.requires_grad) or x.dtype != torch.float32 or m.dtype != torch.float32:
        return activation_filter_torch(x, m)
    return torch.from_numpy(_rt.activation_filter_batch(_np(x, np.float32), _np(m, np.float32)))


def activation_filter_torch(x, m):
    """The same filter in torch ops (differentiable; the x * m product rounds to x's dtype first)."""
    rms = torch.sqrt(torch.sum(m.double() * m.double(), dim=(1, 2), keepdim=True)
                     / (m.shape[1] * m.shape[2]))
    return ((x * m).double() / (rms + 1e-6)).to(x.dtype)
