"""Transformer-encoder baseline (Vaswani et al.; as used for sEMG regression).

Adapted: the window is average-pooled by 20 into 50 Hz tokens, each token's C channels are embedded
linearly, plus a learned positional embedding; two encoder layers (4 heads, d = 64, feed-forward
128, dropout 0.1, pre-norm); mean over tokens; linear head. Shapes for 8 x 1200:

    input                      (B, C, L)              (B, 8, 1200)
    avg-pool 20 / 20, tokens   (B, T, C)              (B, 60, 8)
    embed C -> 64 + position   (B, T, 64)
    2 x encoder layer          (B, T, 64)
    mean over tokens           (B, 64)
    FC 64 -> 1                 (B, 1)                 normalised angle
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.baseline_base import AngleBaseline


class TransformerBaseline(AngleBaseline):
    def __init__(self, channels: int, length: int, d_model: int = 64, pool: int = 20):
        super().__init__(channels, length)
        self.pool = min(pool, length)
        T = length // self.pool
        self.embed = nn.Linear(channels, d_model)
        self.position = nn.Parameter(torch.zeros(1, T, d_model))
        nn.init.normal_(self.position, std=0.02)
        layer = nn.TransformerEncoderLayer(d_model, 4, 2 * d_model, dropout=0.1, batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, 2, enable_nested_tensor=False)
        self.head = nn.Linear(d_model, 1)

    def forward(self, x):  # (B, C, L) -> {"angle": (B, 1)}
        tok = F.avg_pool1d(x, self.pool).transpose(1, 2)         # (B, T, C)
        h = self.encoder(self.embed(tok) + self.position)        # (B, T, 64)
        return {"angle": self.head(h.mean(dim=1))}               # (B, 1)
