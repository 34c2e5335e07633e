"""The spatio-temporal encoder of Table I (shared by the main model and the timing predictor).

Shapes for the paper's 8 x 1200 window (C channels, L samples; B = batch). Table I's text says
kernel 10 / pool stride 2, but its output shapes only work with the kernels and pools below, which
the decoder mirrors exactly (docs/model.md, "Readings of Table I").

    input                      (B, C, L)              (B, 8, 1200)
    spatial conv C -> C        (B, C, L)              (B, 8, 1200)    across electrodes, linear
    fold channels              (B*C, L, 1)            (4096/B.., 1200, 1)
    conv k=6 (1 -> 16)         (B*C, L-5, 16)         (., 1195, 16)
    max-pool 5/5               (B*C, T1, 16)          (., 239, 16)    T1 = (L - 5) // 5
    LeakyReLU(0.2), BN(16)
    conv k=5 (16 -> 16)        (B*C, T1-4, 16)        (., 235, 16)
    max-pool 5/5               (B*C, T2, 16)          (., 47, 16)     T2 = (T1 - 4) // 5
    LeakyReLU(0.2), BN(16)
    flatten                    (B, C*T2*16)           (B, 6016)       order (channel, time, filter)

Conv + pool pairs run as polyphase matrix products (layers.ConvPool); numerically the same as the
nn.Conv2d stack in plain.py (tested).
"""
from __future__ import annotations

import torch.nn as nn

from gaitcast.training.models.layers import ChannelsLastBN, ConvPool, SpatialConv
from gaitcast.errors import ConfigError

FILTERS = 16
KERNELS = (6, 5)
POOL = 5
SLOPE = 0.2


def encoder_lengths(length: int) -> tuple[int, int]:
    """(T1, T2): time steps after the first and second conv+pool block."""
    t1 = (length - KERNELS[0] + 1) // POOL
    t2 = (t1 - KERNELS[1] + 1) // POOL
    return t1, t2


class Encoder(nn.Module):
    """(B, C, L) z-scored window -> (B, C*T2*16) features."""
    def __init__(self, channels: int, length: int):
        super().__init__()
        t1, t2 = encoder_lengths(length)
        if t2 < 1:

            raise ConfigError(f"window of {length} samples is too short for the Table I encoder "
                              f"(needs at least {POOL * (POOL * 1 + KERNELS[1] - 1) + KERNELS[0] - 1} samples)")
        self.channels, self.length, self.t1, self.t2 = channels, length, t1, t2
        self.spatial = SpatialConv(channels, channels)
        self.block1 = ConvPool(1, FILTERS, KERNELS[0], POOL, SLOPE)
        self.bn1 = ChannelsLastBN(FILTERS)
        self.block2 = ConvPool(FILTERS, FILTERS, KERNELS[1], POOL, SLOPE)
        self.bn2 = ChannelsLastBN(FILTERS)

    @property
    def out_features(self) -> int:
        return self.channels * self.t2 * FILTERS

    @property
    def feature_shape(self) -> tuple[int, int, int]:
        return self.channels, self.t2, FILTERS

    def forward(self, x):  # (B, C, L) -> (B, C*T2*16)
        B, C, L = x.shape
        h = self.spatial(x).reshape(B * C, L, 1)                 # (B*C, L, 1)
        h = self.bn1(self.block1(h))      # conv+pool+LeakyReLU fused: (B*C, T1, 16)
        h = self.bn2(self.block2(h))      # (B*C, T2, 16)
        return h.reshape(B, -1)                                   # (B, C*T2*16)
