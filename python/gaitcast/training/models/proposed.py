"""The proposed model (Fig. 1): Table I encoder + pattern/amplitude heads + activation decoder.

Switches (the paper's ablation, Table V):
    A decouple            on: pattern head G (B, 1) and amplitude head [mu, sigma] (B, 2),
                              angle = mu * G + sigma;  off: one angle head (B, 1)
    B predict_activation  on: activation decoder predicts the window's mask slice (B, C, L)
    C activation_filter   on: the input window is multiplied by its mask slice / RMS(slice) before
                              the encoder (done by the data pipeline / runtime; no weights here)
    R angle_loss          (gaitcast's, needs A) training adds L4, the error of the reconstructed
                              angle mu*G + sigma (steps.main_loss); same network, same outputs
    D detach_amplitude    (needs A) the amplitude head reads the encoder feature detached: L2 trains
                              the amplitude head only, not the encoder (eq. 8 read literally)
    U angle_units         (needs A) L1 and L2 in angle units (steps.main_loss): 1 deg of mu, sigma
                              or mu*G error costs like 1 deg of angle error
    S select_angle        early stopping / model selection on the validation angle RMSE (deg)
                              instead of the training loss (steps.train_main); training only

    input                      (B, C, L)              (B, 8, 1200)
    encoder                    (B, C*T2*16)           (B, 6016)
    pattern head 6016->500->50->1 (B, 1)              normalised G
    amplitude head 6016->500->50->2 (B, 2)            normalised [mu, sigma]
    (A off) angle head 6016->500->50->1 (B, 1)        normalised angle
    (B on) decoder             (B, C, L)              mask slice in [0, 1]

Targets are trained normalised (z-scored with training-set statistics, stored as buffers); the
`denormalise` step (and the export wrapper) returns degrees / the pattern's own unit.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from gaitcast.training.models.decoder import ActivationDecoder
from gaitcast.training.models.encoder import Encoder
from gaitcast.training.models.layers import mlp


class GaitModel(nn.Module):
    def __init__(self, channels: int, length: int, decouple: bool = True,
                 predict_activation: bool = True, activation_filter: bool = True, angle_loss: bool = False,
                 detach_amplitude: bool = False, angle_units: bool = False, select_angle: bool = False):
        super().__init__()
        for on, letter in ((angle_loss, "R"), (detach_amplitude, "D"), (angle_units, "U")):
            if on and not decouple:
                raise ValueError(f"switch {letter} needs decouple (switch A)")
        self.angle_loss = bool(angle_loss)
        self.detach_amplitude, self.angle_units = bool(detach_amplitude), bool(angle_units)
        self.select_angle = bool(select_angle)
        self.channels, self.length = channels, length
        self.decouple, self.predict_activation = bool(decouple), bool(predict_activation)
        self.activation_filter = bool(activation_filter)
        self.encoder = Encoder(channels, length)
        n = self.encoder.out_features
        if self.decouple:
            self.pattern_head = mlp(n, (500, 50), 1)
            self.amplitude_head = mlp(n, (500, 50), 2)
        else:
            self.angle_head = mlp(n, (500, 50), 1)
        self.decoder = ActivationDecoder(channels, length) if self.predict_activation else None
        k = 3 if self.decouple else 1  # [G, mu, sigma] or [angle]
        self.register_buffer("target_mean", torch.zeros(k))
        self.register_buffer("target_std", torch.ones(k))

    @property
    def outputs(self) -> tuple[str, ...]:
        return ("pattern", "amplitude") if self.decouple else ("angle",)

    def forward(self, x):  # (B, C, L) -> dict of normalised outputs
        h = self.encoder(x)
        if self.decouple:  # D: no gradient from the amplitude head (L2) into the encoder
            out = {"pattern": self.pattern_head(h),
                   "amplitude": self.amplitude_head(h.detach() if self.detach_amplitude else h)}
        else:
            out = {"angle": self.angle_head(h)}
        if self.decoder is not None:
            out["mask"] = self.decoder(h)
        return out

    def denormalise(self, out: dict) -> dict:
        """Normalised outputs -> physical: pattern, mu, sigma (deg), angle (deg), all (B,)."""
        m, s = self.target_mean, self.target_std
        if self.decouple:
            g = out["pattern"][:, 0] * s[0] + m[0]
            mu = out["amplitude"][:, 0] * s[1] + m[1]
            sg = out["amplitude"][:, 1] * s[2] + m[2]
            return {"pattern": g, "mu": mu, "sigma": sg, "angle": mu * g + sg}
        return {"angle": out["angle"][:, 0] * s[0] + m[0]}


class GaitModelExport(nn.Module):
    """What the exporter traces as model.onnx (no activation decoder).

    `window` (1, C, L), already mask-filtered when the variant uses C ->
    decoupled: `pattern` (1, 1), `amplitude` (1, 2) = [mu, sigma] in degrees; else `angle` (1, 1).
    """

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(getattr(self.model, "outputs", ("angle",)))

    def forward(self, window):
        m = self.model
        h = m.encoder(window) if hasattr(m, "encoder") else None
        if getattr(m, "decouple", False):
            s, mu = m.target_std, m.target_mean
            g = m.pattern_head(h) * s[0:1] + mu[0:1]
            amp = m.amplitude_head(h) * s[1:3] + mu[1:3]
            return g, amp
        out = m.angle_head(h) if h is not None else m(window)["angle"]
        return out * m.target_std[0:1] + m.target_mean[0:1]
