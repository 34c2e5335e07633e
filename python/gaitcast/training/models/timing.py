"""Timing predictor (training step 1): the Table I encoder with its own weights and a phase head.

    input                      (B, C, L)
    encoder                    (B, C*T2*16)           (B, 6016) for 8 x 1200
    head 6016 -> 500 -> 50 -> 4 (B, 4)                 (cos, sin) of 2*pi*phase_start, 2*pi*phase_end

Phase wraps at 0/1 (0.99 and 0.01 are 0.02 apart, not 0.98): predicting the point on the unit circle
makes the regression target continuous; phases = atan2(sin, cos) / (2*pi) mod 1.
"""
from __future__ import annotations

import math

import torch
import torch.nn as nn

from gaitcast.training.models.encoder import Encoder
from gaitcast.training.models.layers import mlp


def phases_to_circle(phase_start, phase_end):
    """(B,), (B,) phases in [0, 1) -> (B, 4) targets (cos, sin, cos, sin)."""
    a, b = 2 * math.pi * phase_start, 2 * math.pi * phase_end
    return torch.stack([torch.cos(a), torch.sin(a), torch.cos(b), torch.sin(b)], dim=1)


def circle_to_phases(out):
    """(B, 4) -> (B, 2) phases in [0, 1)."""
    p = torch.atan2(out[:, 1::2], out[:, 0::2]) / (2 * math.pi)
    return torch.remainder(p, 1.0)


class TimingPredictor(nn.Module):
    def __init__(self, channels: int, length: int):
        super().__init__()
        self.channels, self.length = channels, length
        self.encoder = Encoder(channels, length)
        self.head = mlp(self.encoder.out_features, (500, 50), 4)

    def forward(self, x):  # (B, C, L) -> (B, 4)
        return self.head(self.encoder(x))

    def phases(self, x):  # (B, C, L) -> (B, 2) = [phase_start, phase_end]
        return circle_to_phases(self.forward(x))


class TimingExport(nn.Module):
    """What the exporter traces as timing.onnx: `window` (1, C, L) -> `phase` (1, 2) in [0, 1)."""

    def __init__(self, timing: TimingPredictor):
        super().__init__()
        self.timing = timing

    def forward(self, window):
        return self.timing.phases(window)
