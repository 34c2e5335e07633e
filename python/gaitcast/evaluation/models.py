"""The model interface the grid runner uses, and the registry of model names.

A model is a `fit(task) -> Fitted` function. `task.train` and `task.calib` are everything it may
learn from (normalisation statistics, masks, early-stopping validation: the leakage rule); the test
recordings reach it only through `Fitted.predict(rec, starts)`, after fitting. `starts` are the
window start samples the evaluator scores (windows with a valid label); predict returns one value
per start: {"angle": (N,)} in degrees, plus "pattern", "mu", "sigma" for decoupled models.

Names: the built-in `mean` and `ridge` (gaitcast.evaluation.ridge), the torch models of
gaitcast.training (`TORCH_MODELS`, adapter in gaitcast.training.evaluation_models), or "module:function"
for a lab's own model.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from gaitcast.data.recording import Recording
from gaitcast.errors import ConfigError

TORCH_MODELS = ("proposed", "baseline", "lstm", "tcn", "transformer", "timesnet", "adabn", "envelope")
BUILTIN = {"mean": "gaitcast.evaluation.ridge:fit_mean", "ridge": "gaitcast.evaluation.ridge:fit_ridge",
           "oracle": "gaitcast.training.oracle:fit"}
ORACLE_VARIANTS = ("DT_I", "DT_W", "MEMD_I", "MEMD_W")  # Table VIII (gaitcast.training.oracle)
VARIANT_LETTERS = "ABCRDUS"  # the paper's A, B, C, then gaitcast's R, D, U, S (docs/model.md)
NEEDS_A = "RDU"


@dataclass
class FitTask:
    train: list[Recording]
    calib: list[Recording]
    config: dict                      # the cell's resolved config (model, variant, seed, epochs, ...)
    target_mask: np.ndarray | None    # (bins, C) principal mask for the target, None if not needed
    mask_source: str | None           # "calibration" or "training-average" (k = 0)
    work_dir: Path | None = None      # checkpoints of an interrupted cell live here
    log: Callable[[str], None] = field(default=lambda msg: None)


class Fitted(Protocol):
    def predict(self, rec: Recording, starts: np.ndarray) -> dict: ...

    def state(self) -> dict: ...


def resolve(name: str) -> Callable[[FitTask], Fitted]:
    """The fit function of a model name (see the module docstring)."""
    target = BUILTIN.get(name)
    if target is None and name in TORCH_MODELS:
        target = "gaitcast.training.evaluation_models:fit"
    if target is None and ":" in name:
        target = name
    if target is None:
        raise ConfigError(f"unknown model {name!r}; use one of {', '.join(list(BUILTIN) + list(TORCH_MODELS))} "
                          "or module:function")
    mod, _, attr = target.partition(":")
    try:
        fn = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"model {name!r}: cannot load {target} ({exc})") from exc
    return fn


def normalise_variant(model: str, variant) -> str:
    """Variants are subsets of the switches A, B, C (the paper's) and gaitcast's R (reconstructed-angle
    loss), D (amplitude head on a detached feature), U (decoupled losses in angle units), S (selection
    on the validation angle RMSE); R, D and U need A. Written in the order ABCRDUS ("ABC", "AC",
    "ABCR", "ADU", ...; "none" for none); only the proposed model has them, `oracle` its Table VIII
    variants (DT_I, DT_W, MEMD_I, MEMD_W); every other model is "-"."""
    if model == "oracle":
        v = str(variant if variant is not None else "").strip().upper()
        if v not in ORACLE_VARIANTS:
            raise ConfigError(f"oracle variant {variant!r}: use one of {', '.join(ORACLE_VARIANTS)}")
        return v
    if model != "proposed":
        return "-"
    v = str(variant if variant is not None else "ABC").strip().upper()
    if v in ("NONE", "", "0"):
        return "none"
    bad = sorted(set(v) - set(VARIANT_LETTERS))
    if bad:
        raise ConfigError(f"variant {variant!r}: unknown switch(es) {bad}; use letters from "
                          f"{', '.join(VARIANT_LETTERS)} or 'none'")
    for c in NEEDS_A:
        if c in v and "A" not in v:
            raise ConfigError(f"variant {variant!r}: {c} needs A (decoupling); add A")
    return "".join(c for c in VARIANT_LETTERS if c in v)


def uses_mask(model: str, variant: str) -> bool:
    """Models whose training or prediction needs the target's principal activation mask."""
    return model == "proposed" and variant != "none" and ("B" in variant or "C" in variant)
