"""The networks: one per file. `build_model(name, channels, length, variant)` is the registry.

Names: "proposed" (GaitModel with the A/B/C/R switches of `variant`), "stcnn" (the paper's baseline),
"lstm", "tcn", "transformer", "timesnet", "adabn" (stcnn + batch-norm re-estimation at step 3).
"""
from __future__ import annotations

from dataclasses import dataclass

from gaitcast.errors import ConfigError
from gaitcast.training.models.adabn import AdaBNBaseline
from gaitcast.training.models.lstm import LSTMBaseline
from gaitcast.training.models.proposed import GaitModel
from gaitcast.training.models.stcnn import SpatioTemporalCNN
from gaitcast.training.models.tcn import TCNBaseline
from gaitcast.training.models.timesnet import TimesNetBaseline
from gaitcast.training.models.transformer import TransformerBaseline

MODELS = ("proposed", "stcnn", "lstm", "tcn", "transformer", "timesnet", "adabn")


@dataclass(frozen=True)
class Variant:
    """Switches of the proposed model: A decoupling, B activation prediction, C activation filter
    (the paper's Table V), and R, gaitcast's own: the reconstructed-angle loss L4 (needs A)."""

    A: bool = True
    B: bool = True
    C: bool = True
    R: bool = False

    @classmethod
    def parse(cls, text) -> "Variant":
        """'A,B,C', 'A,C', 'ABC', 'none' / '' (all off)."""
        if isinstance(text, Variant):
            return text
        s = str(text).upper().replace(",", "").replace(" ", "").replace("+", "")
        if s in ("", "NONE", "-"):
            return cls(False, False, False)
        bad = set(s) - set("ABCR")
        if bad:
            raise ConfigError(f"variant {text!r}: unknown switch(es) {sorted(bad)}; use letters A, B, C, R "
                              "(e.g. 'A,B,C' or 'A,C,R'), or 'none'")
        if "R" in s and "A" not in s:
            raise ConfigError(f"variant {text!r}: R (the loss on the reconstructed angle mu*G + sigma) needs "
                              "A (decoupling); add A or drop R")
        return cls("A" in s, "B" in s, "C" in s, "R" in s)

    def __str__(self) -> str:
        return ",".join(k for k in "ABCR" if getattr(self, k)) or "none"


def build_model(name: str, channels: int, length: int, variant="A,B,C"):
    name = str(name).lower()
    if name == "proposed":

        v = Variant.parse(variant)
        return GaitModel(channels, length, decouple=v.A, predict_activation=v.B, activation_filter=v.C,
                         angle_loss=v.R)
    baselines = {"stcnn": SpatioTemporalCNN, "adabn": AdaBNBaseline, "lstm": LSTMBaseline, "tcn": TCNBaseline,
                 "transformer": TransformerBaseline, "timesnet": TimesNetBaseline}
    if name not in baselines:
        raise ConfigError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}")
    return baselines[name](channels, length)
