"""Training-side activation masking in torch: batched mask slices and the activation filter.

`mask_slices` is the contract formula of gaitcast.data.masks.mask_slice (the C++ runtime implements
the same), vectorised over a batch so that every training window can get its own randomly perturbed
phases; the tests prove it equal to the numpy function.
"""
from __future__ import annotations

import torch


def mask_slices(masks, subject, phase_start, phase_end, length: int):
    """Mask slices (B, C, L) float32.

    masks (S, bins, C) per-subject principal masks; subject (B,) int index into masks;
    phase_start, phase_end (B,) phases. Phase arithmetic is float64 (as the numpy reference).
    """
    masks = torch.as_tensor(masks)
    bins = masks.shape[1]
    ps = torch.as_tensor(phase_start, dtype=torch.float64)
    pe = torch.as_tensor(phase_end, dtype=torch.float64)
    span = torch.remainder(pe - ps, 1.0)
    span = torch.where(span < 1e-6, torch.ones_like(span), span)
    denom = max(length - 1, 1)
    i = torch.arange(length, dtype=torch.float64) / denom
    p = torch.remainder(ps[:, None] + span[:, None] * i[None, :], 1.0)     # (B, L)
    xk = p * bins - 0.5
    k0 = torch.floor(xk)
    w = (xk - k0).to(masks.dtype)[..., None]                               # (B, L, 1)
    k0 = torch.remainder(k0.long(), bins)
    k1 = torch.remainder(k0 + 1, bins)
    subj = torch.as_tensor(subject, dtype=torch.long)[:, None]
    m = (1 - w) * masks[subj, k0] + w * masks[subj, k1]                    # (B, L, C)
    return m.to(torch.float32).transpose(1, 2)                             # (B, C, L)


def activation_filter(x, m):
    """filtered = x * m / (sqrt(mean(m**2)) + 1e-6), mean per window over its C*L elements."""
    rms = torch.sqrt(torch.mean(m.double() ** 2, dim=(1, 2), keepdim=True)).to(x.dtype)
    return x * m / (rms + 1e-6)
