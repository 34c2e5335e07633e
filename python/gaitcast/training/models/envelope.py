"""Compact envelope CNN: per-channel EMG envelopes at 100 Hz, three temporal convolutions, a small head.

Why: the real recordings are short (the shared UCI set has 330 s in all) and the Table I networks
feed 1 s of 1000-1200 Hz samples into 6016 -> 500 dense layers (about 3 M head weights). Gait
kinematics live in the EMG envelope (< 10 Hz); this model reads only that, with ~20 k weights.

Train/serve parity: the envelope is the network's first layer (an average pool over the rectified,
z-scored window the preprocessing chain already produces), so the C++ runtime and the ONNX graph
compute it exactly as training does; nothing new runs outside the model.

    input                      (B, C, L)              (B, 8, 1200)  rectified, z-scored (gaitcast.dsp)
    envelope avg-pool 2p / p   (B, C, T)              (B, 8, 99)    p = L // 100 (12 at 1200 Hz, 10 at
                                                                     1000 Hz): 100 Hz steps, a 2p-sample
                                                                     boxcar (first null at 50 Hz); the
                                                                     first L mod p samples are dropped
    block1 conv k5 C->16, BN, ReLU  (B, 16, T)        (B, 16, 99)
    block2 conv k5 s2 16->16, BN, ReLU (B, 16, ceil(T/2))  (B, 16, 50)
    block3 conv k5 s2 16->16, BN, ReLU (B, 16, .)     (B, 16, 25)
    head flatten -> 32 -> ReLU -> 1 (B, 1)            normalised angle
"""
from __future__ import annotations

import torch.nn as nn

from gaitcast.training.models.baseline_base import AngleBaseline

ENVELOPE_STEPS = 100  # envelope samples per window (100 Hz for the default 1 s window)


def _block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(cin, cout, 5, stride=stride, padding=2), nn.BatchNorm1d(cout), nn.ReLU())


class EnvelopeCNN(AngleBaseline):
    def __init__(self, channels: int, length: int, width: int = 16, hidden: int = 32):
        super().__init__(channels, length)
        self.pool = max(1, length // ENVELOPE_STEPS)
        if length < 2 * self.pool:
            raise ValueError(f"envelope model: window of {length} samples is too short")
        self.crop = length % self.pool            # keep the most recent samples whole
        self.envelope = nn.AvgPool1d(2 * self.pool, self.pool)
        self.block1 = _block(channels, width, 1)
        self.block2 = _block(width, width, 2)
        self.block3 = _block(width, width, 2)
        t = (length - self.crop) // self.pool - 1
        t = (t - 1) // 2 + 1
        t = (t - 1) // 2 + 1
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(width * t, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x):  # (B, C, L) -> {"angle": (B, 1)}
        e = self.envelope(x[:, :, self.crop:])
        return {"angle": self.head(self.block3(self.block2(self.block1(e))))}
