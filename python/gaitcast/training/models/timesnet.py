"""TimesNet baseline (Wu et al. 2023): 1-D series folded into 2-D by its dominant periods.

Adapted: 50 Hz tokens (avg-pool 20), embedded C -> 32; each TimesBlock finds the top-k (k = 2)
periods of the batch by FFT amplitude, folds the series into (period, T/period) images, applies an
Inception block (2-D convs with kernels 1, 3, 5 averaged, GELU, then back to 32 maps), unfolds, and
sums the k branches weighted by softmax of their FFT amplitudes; residual connection and LayerNorm.
Two blocks, then flatten -> linear head. Shapes for 8 x 1200:

    input                      (B, C, L)              (B, 8, 1200)
    avg-pool 20, tokens        (B, T, C)              (B, 60, 8)
    embed C -> 32              (B, T, 32)
    2 x TimesBlock             (B, T, 32)             per period p: (B, 32, ceil(T/p), p) images
    flatten                    (B, T*32)              (B, 1920)
    FC -> 1                    (B, 1)                 normalised angle

The period search runs in eager mode (it picks integers from the data), so this baseline is for
offline comparison, not for ONNX export.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.baseline_base import AngleBaseline


class Inception(nn.Module):
    def __init__(self, cin: int, cout: int, kernels=(1, 3, 5)):
        super().__init__()
        self.convs = nn.ModuleList(nn.Conv2d(cin, cout, k, padding=k // 2) for k in kernels)

    def forward(self, x):
        return torch.stack([c(x) for c in self.convs], dim=-1).mean(dim=-1)


class TimesBlock(nn.Module):
    def __init__(self, d: int, k: int = 2, hidden: int = 32):
        super().__init__()
        self.k = k
        self.conv = nn.Sequential(Inception(d, hidden), nn.GELU(), Inception(hidden, d))

    def forward(self, x):  # (B, T, d) -> (B, T, d)
        B, T, d = x.shape
        amp = torch.fft.rfft(x, dim=1).abs()                    # (B, T//2+1, d)
        freq = amp.mean(dim=(0, 2))
        freq[0] = 0
        top = torch.topk(freq, min(self.k, freq.numel() - 1)).indices.tolist()
        weights = amp.mean(dim=2)[:, top]                       # (B, k)
        outs = []
        for f in top:
            p = max(1, T // max(1, f))
            rows = -(-T // p)
            h = F.pad(x, (0, 0, 0, rows * p - T)).reshape(B, rows, p, d).permute(0, 3, 1, 2)
            h = self.conv(h).permute(0, 2, 3, 1).reshape(B, rows * p, d)[:, :T]
            outs.append(h)
        w = torch.softmax(weights, dim=1)                        # (B, k)
        return x + (torch.stack(outs, dim=-1) * w[:, None, None, :]).sum(-1)


class TimesNetBaseline(AngleBaseline):
    def __init__(self, channels: int, length: int, d_model: int = 32, pool: int = 20):
        super().__init__(channels, length)
        self.pool = min(pool, length)
        T = length // self.pool
        self.embed = nn.Linear(channels, d_model)
        self.blocks = nn.ModuleList(TimesBlock(d_model) for _ in range(2))
        self.norm = nn.LayerNorm(d_model)
        self.head = nn.Linear(T * d_model, 1)

    def forward(self, x):  # (B, C, L) -> {"angle": (B, 1)}
        h = self.embed(F.avg_pool1d(x, self.pool).transpose(1, 2))    # (B, T, 32)
        for blk in self.blocks:
            h = self.norm(blk(h))                                      # (B, T, 32)
        return {"angle": self.head(F.gelu(h).flatten(1))}             # (B, 1)
