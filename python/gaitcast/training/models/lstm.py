"""LSTM baseline (Yi et al.): three LSTM layers and two fully connected layers.

Adapted to a 1000-1200-sample window: a 1200-step recurrence is slow on a CPU and sEMG's useful
envelope content is below ~25 Hz, so the window is first average-pooled by `pool` (20: 1 kHz ->
50 Hz steps). Shapes for 8 x 1200:

    input                      (B, C, L)              (B, 8, 1200)
    avg-pool 20 / 20           (B, C, L//20)          (B, 8, 60)
    to time-major              (B, T, C)              (B, 60, 8)
    LSTM x3 (hidden 64)        (B, T, 64)             (B, 60, 64)
    last step                  (B, 64)
    FC 64 -> 32, LeakyReLU     (B, 32)
    FC 32 -> 1                 (B, 1)                 normalised angle
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.baseline_base import AngleBaseline


class LSTMBaseline(AngleBaseline):
    def __init__(self, channels: int, length: int, hidden: int = 64, pool: int = 20):
        super().__init__(channels, length)
        self.pool = min(pool, length)
        self.lstm = nn.LSTM(channels, hidden, num_layers=3, batch_first=True)
        self.fc1 = nn.Linear(hidden, 32)
        self.fc2 = nn.Linear(32, 1)

    def forward(self, x):  # (B, C, L) -> {"angle": (B, 1)}
        h = F.avg_pool1d(x, self.pool).transpose(1, 2)          # (B, T, C)
        h, _ = self.lstm(h)                                     # (B, T, hidden)
        h = F.leaky_relu(self.fc1(h[:, -1]), 0.2)               # (B, 32)
        return {"angle": self.fc2(h)}                           # (B, 1)
