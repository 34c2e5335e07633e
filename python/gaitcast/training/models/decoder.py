"""Activation decoder (auxiliary branch B; dropped at export): encoder features -> the window's mask slice.

It mirrors the encoder (Table I): each pool becomes a nearest upsampling by 5, each conv a
transposed conv with the same kernel, the spatial conv a transposed spatial conv. For 8 x 1200:

    features                   (B, C*T2*16)           (B, 6016)
    unflatten                  (B*C, T2, 16)          (., 47, 16)
    upsample x5, convT k=5     (B*C, 5*T2+4, 16)      (., 239, 16)
    LeakyReLU(0.2), BN(16)
    upsample x5, convT k=6     (B*C, 5*(5*T2+4)+5, 1) (., 1200, 1)
    unfold channels            (B, C, L')             (B, 8, 1200)
    pad/crop to L (edge)       (B, C, L)                              only when L is not 25*T2+25
    transposed spatial conv    (B, C, L)
    sigmoid                    (B, C, L)              mask values are in [0, 1]
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.encoder import FILTERS, KERNELS, POOL, SLOPE, encoder_lengths
from gaitcast.training.models.layers import ChannelsLastBN, SpatialConv, UpConvTranspose


def fit_length(y, length: int):
    """Crop or edge-pad the last dim of (B, C, L') to `length`."""
    Lp = y.shape[-1]
    if Lp == length:
        return y
    if Lp > length:
        return y[..., :length]
    return torch.cat([y, y[..., -1:].expand(*y.shape[:-1], length - Lp)], dim=-1)


class ActivationDecoder(nn.Module):
    """(B, C*T2*16) -> (B, C, L) predicted mask slice in [0, 1]."""

    def __init__(self, channels: int, length: int):
        super().__init__()
        self.channels, self.length = channels, length
        self.t2 = encoder_lengths(length)[1]
        self.up1 = UpConvTranspose(FILTERS, FILTERS, KERNELS[1], POOL, SLOPE)
        self.bn1 = ChannelsLastBN(FILTERS)
        self.up2 = UpConvTranspose(FILTERS, 1, KERNELS[0], POOL)
        self.spatial = SpatialConv(channels, channels)

    def forward(self, h):  # (B, C*T2*16) -> (B, C, L)
        B = h.shape[0]
        z = h.reshape(B * self.channels, self.t2, FILTERS)        # (B*C, T2, 16)
        z = self.bn1(self.up1(z))          # upsample+convT+LeakyReLU fused: (B*C, 5*T2+4, 16)
        z = self.up2(z).reshape(B, self.channels, -1)             # (B, C, L')
        z = fit_length(z, self.length)                            # (B, C, L)
        return torch.sigmoid(self.spatial(z))                     # (B, C, L)
