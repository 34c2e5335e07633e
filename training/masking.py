"""Training-side activation masking in torch: batched mask slices and the activation filter.

`mask_slices` is the contract formula of gaitcast.data.masks.mask_slice (the C++ runtime implements
the same), vectorised over a batch so that every training window can get its own randomly perturbed
phases; the tests prove it equal to the numpy function to float32 rounding (1e-6): the phase
arithmetic is the same float64 code, the final interpolation is a lerp (one pass instead of three).
"""
from __future__ import annotations

import torch


def mask_slices(masks, subject, phase_start, phase_end, length: int):
    """Mask slices (B, C, L) float32.

    masks (S, bins, C) per-subject principal masks; subject (B,) int index into masks;
    phase_start, phase_end (B,) phases. Phase arithmetic is float64 (as the numpy reference).
    """
    masks = torch.as_tensor(masks)
    S, bins, C = masks.shape
    ps = torch.as_tensor(phase_start, dtype=torch.float64)
    pe = torch.as_tensor(phase_end, dtype=torch.float64)
    B = ps.shape[0]
    span = torch.remainder(pe - ps, 1.0)
    span = torch.where(span < 1e-6, torch.ones_like(span), span)
    denom = max(length - 1, 1)
    i = torch.arange(length, dtype=torch.float64) / denom
    p = ps[:, None] + span[:, None] * i[None, :]
    p = p - torch.floor(p)                 # = p mod 1 exactly (as numpy's %), cheaper than remainder
    xk = p * bins - 0.5
    k0 = torch.floor(xk)
    w = (xk - k0).to(masks.dtype)[:, None, :]                              # (B, 1, L)
    k0 = torch.remainder(k0.long(), bins)
    k1 = torch.remainder(k0 + 1, bins)
    # gather straight into the channels-first layout: (B, C, bins) rows indexed by (B, 1, L) bins
    rows = masks.transpose(1, 2)[torch.as_tensor(subject, dtype=torch.long)]  # (B, C, bins)
    m0 = torch.gather(rows, 2, k0[:, None, :].expand(B, C, length))
    m1 = torch.gather(rows, 2, k1[:, None, :].expand(B, C, length))
    # lerp = m0 + w (m1 - m0): the contract's (1 - w) m0 + w m1 up to float rounding, 5x faster
    return torch.lerp(m0, m1, w).to(torch.float32)                          # (B, C, L)


def activation_filter(x, m):
    """filtered = x * m / (sqrt(mean(m**2)) + 1e-6), mean per window over its C*L elements."""
    rms = torch.sqrt(torch.sum(m * m, dim=(1, 2), keepdim=True, dtype=torch.float64)
                     / (m.shape[1] * m.shape[2])).to(x.dtype)
    return x * m / (rms + 1e-6)
