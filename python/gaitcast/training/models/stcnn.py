"""Spatio-temporal CNN baseline (Banville/Chambon style; the paper's baseline, Table II).

Exactly the Table I encoder with one direct angle head and no auxiliary branch: the proposed
`GaitModel` with all switches off (A, B, C = off). Shapes: (B, C, L) -> encoder (B, C*T2*16) ->
6016 -> 500 -> 50 -> 1 -> `angle` (B, 1).
"""
from __future__ import annotations

from gaitcast.training.models.proposed import GaitModel


class SpatioTemporalCNN(GaitModel):
    def __init__(self, channels: int, length: int):
        super().__init__(channels, length, decouple=False, predict_activation=False, activation_filter=False)
