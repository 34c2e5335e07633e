"""Common part of the angle-regression baselines: the target scaler buffers and output names, so the
training loop, `predict` and the export wrapper treat every baseline like the non-decoupled model."""
from __future__ import annotations

import torch
import torch.nn as nn


class AngleBaseline(nn.Module):
    decouple = False
    predict_activation = False
    activation_filter = False
    outputs = ("angle",)

    def __init__(self, channels: int, length: int):
        super().__init__()
        self.channels, self.length = channels, length
        self.register_buffer("target_mean", torch.zeros(1))
        self.register_buffer("target_std", torch.ones(1))

    def denormalise(self, out: dict) -> dict:
        return {"angle": out["angle"][:, 0] * self.target_std[0] + self.target_mean[0]}
