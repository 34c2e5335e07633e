"""TCN baseline (Bai et al. 2018): residual blocks of dilated causal convolutions.

Adapted: the window is average-pooled by 10 (1 kHz -> 100 Hz steps) so that four blocks with
kernel 3 and dilations 1, 2, 4, 8 (receptive field 1 + 2*(3-1)*(1+2+4+8) = 61 steps = 0.61 s) see
most of the window; the last time step feeds a linear head. Shapes for 8 x 1200:

    input                      (B, C, L)              (B, 8, 1200)
    avg-pool 10 / 10           (B, C, L//10)          (B, 8, 120)
    block d=1 (C -> 32)        (B, 32, T)             two causal convs k=3, ReLU, dropout 0.1,
    block d=2, 4, 8 (32 -> 32) (B, 32, T)             1x1 conv on the residual when C != 32
    last step                  (B, 32)
    FC 32 -> 1                 (B, 1)                 normalised angle
"""
from __future__ import annotations

import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.baseline_base import AngleBaseline


class CausalBlock(nn.Module):
    def __init__(self, cin: int, cout: int, kernel: int, dilation: int, dropout: float = 0.1):
        super().__init__()
        self.pad = (kernel - 1) * dilation
        self.conv1 = nn.Conv1d(cin, cout, kernel, dilation=dilation)
        self.conv2 = nn.Conv1d(cout, cout, kernel, dilation=dilation)
        self.drop = nn.Dropout(dropout)
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x):  # (B, cin, T) -> (B, cout, T)
        h = self.drop(F.relu(self.conv1(F.pad(x, (self.pad, 0)))))
        h = self.drop(F.relu(self.conv2(F.pad(h, (self.pad, 0)))))
        return F.relu(h + self.skip(x))


class TCNBaseline(AngleBaseline):
    def __init__(self, channels: int, length: int, width: int = 32, pool: int = 10):
        super().__init__(channels, length)
        self.pool = min(pool, length)
        dil = (1, 2, 4, 8)
        self.blocks = nn.Sequential(*[CausalBlock(channels if i == 0 else width, width, 3, d)
                                      for i, d in enumerate(dil)])
        self.head = nn.Linear(width, 1)

    def forward(self, x):  # (B, C, L) -> {"angle": (B, 1)}
        h = self.blocks(F.avg_pool1d(x, self.pool))             # (B, 32, T)
        return {"angle": self.head(h[:, :, -1])}                # (B, 1)
