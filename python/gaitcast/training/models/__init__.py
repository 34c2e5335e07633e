"""The networks: one per file. `build_model(name, channels, length, variant)` is the registry.

Names: "proposed" (GaitModel with the A/B/C/R/D/U/S switches of `variant`), "stcnn" (the paper's baseline),
"lstm", "tcn", "transformer", "timesnet", "adabn" (stcnn + batch-norm re-estimation at step 3),
"envelope" (a compact CNN on 100 Hz per-channel envelopes).
"""
from __future__ import annotations

from dataclasses import dataclass

from gaitcast.errors import ConfigError
from gaitcast.training.models.adabn import AdaBNBaseline
from gaitcast.training.models.envelope import EnvelopeCNN
from gaitcast.training.models.lstm import LSTMBaseline
from gaitcast.training.models.proposed import GaitModel
from gaitcast.training.models.stcnn import SpatioTemporalCNN
from gaitcast.training.models.tcn import TCNBaseline
from gaitcast.training.models.timesnet import TimesNetBaseline
from gaitcast.training.models.transformer import TransformerBaseline

MODELS = ("proposed", "stcnn", "lstm", "tcn", "transformer", "timesnet", "adabn", "envelope")
LETTERS = "ABCRDUS"  # the order a variant is written in (the paper's A, B, C first)
NEEDS_A = {"R": "the loss on the reconstructed angle mu*G + sigma", "D": "the amplitude head on a detached feature",
           "U": "the decoupled losses in angle units"}


@dataclass(frozen=True)
class Variant:
    """Switches of the proposed model: A decoupling, B activation prediction, C activation filter
    (the paper's Table V); gaitcast's own: R the reconstructed-angle loss L4, and three readings of
    the paper's decoupling where it leaves the code open (docs/model.md, "Readings of decoupling"):
    D the amplitude head on a detached encoder feature (L2 does not train the encoder, eq. 8 read
    literally), U L1 and L2 in angle units, S model selection (early stopping) on the validation
    angle RMSE. R, D and U need A."""

    A: bool = True
    B: bool = True
    C: bool = True
    R: bool = False
    D: bool = False
    U: bool = False
    S: bool = False

    @classmethod
    def parse(cls, text) -> "Variant":
        """'A,B,C', 'A,C', 'ABC', 'A,D,U,S', 'none' / '' (all off)."""
        if isinstance(text, Variant):
            return text
        s = str(text).upper().replace(",", "").replace(" ", "").replace("+", "")
        if s in ("", "NONE", "-"):
            return cls(False, False, False)
        bad = set(s) - set(LETTERS)
        if bad:
            raise ConfigError(f"variant {text!r}: unknown switch(es) {sorted(bad)}; use letters "
                              f"{', '.join(LETTERS)} (e.g. 'A,B,C' or 'A,D,U'), or 'none'")
        for k, what in NEEDS_A.items():
            if k in s and "A" not in s:
                raise ConfigError(f"variant {text!r}: {k} ({what}) needs A (decoupling); add A or drop {k}")
        return cls(**{k: k in s for k in LETTERS})

    def __str__(self) -> str:
        return ",".join(k for k in LETTERS if getattr(self, k)) or "none"


def build_model(name: str, channels: int, length: int, variant="A,B,C"):
    name = str(name).lower()
    if name == "proposed":

        v = Variant.parse(variant)
        return GaitModel(channels, length, decouple=v.A, predict_activation=v.B, activation_filter=v.C,
                         angle_loss=v.R, detach_amplitude=v.D, angle_units=v.U, select_angle=v.S)
    baselines = {"stcnn": SpatioTemporalCNN, "adabn": AdaBNBaseline, "lstm": LSTMBaseline, "tcn": TCNBaseline,
                 "transformer": TransformerBaseline, "timesnet": TimesNetBaseline, "envelope": EnvelopeCNN}
    if name not in baselines:
        raise ConfigError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}")
    return baselines[name](channels, length)
