"""Adapter from the grid's model interface to gaitcast.training (the paper's networks and baselines).

Training is gaitcast.training's own code (`train_pipeline`, `predict`): this module only builds the
training config of a unit and hands over the fold's training and calibration recordings and the
target's mask. Config, in order: the training defaults, the grid's `train` overrides (nested
tables, e.g. {"data": {"max_windows": 200}}), then the unit's own axes — model.name, model.variant,
data.threshold, optim.seed, the window spec, and `epochs` (sets timing.epochs and main.epochs;
fine-tuning keeps finetune.epochs, the paper's 10, unless the overrides change it).
"""
from __future__ import annotations

import copy
import os

import numpy as np
import torch

from gaitcast.evaluation.runner import WORKER_THREADS_ENV

from gaitcast.errors import ConfigError
from gaitcast.training.config import load_config, merge
from gaitcast.training.predict import predict
from gaitcast.training.run import train_pipeline


def training_config(u: dict) -> dict:
    cfg = load_config(None, copy.deepcopy(u.get("train") or {}))
    axes = {"model": {"name": u["model"]},
            "data": {"window_s": u["window_s"], "stride_s": u["stride_s"], "horizon_s": u["horizon_s"]},
            "optim": {"seed": int(u["seed"])}}
    if u["model"] == "proposed":
        v = u["variant"]
        axes["model"]["variant"] = "none" if v == "none" else ",".join(v)
    if u.get("threshold") not in (None, "-"):
        axes["data"]["threshold"] = u["threshold"]
    if u.get("epochs"):
        axes["timing"] = {"epochs": int(u["epochs"])}
        axes["main"] = {"epochs": int(u["epochs"])}
    if u.get("threads"):
        axes["optim"]["threads"] = int(u["threads"])
    return merge(cfg, axes, " (evaluation unit)")


class TorchFitted:
    def __init__(self, run):
        self.run = run

    def predict(self, rec, starts):
        out = predict(self.run, rec, starts)
        return {k: out.get(k) for k in ("angle", "pattern", "mu", "sigma")}

    def state(self):
        """What was learnt: the target's normalisation, the run's mask, every weight and buffer."""
        params = [p.detach().double().numpy().ravel() for p in self.run.model.state_dict().values()
                  if hasattr(p, "numpy")]
        if self.run.timing is not None:
            params += [p.detach().double().numpy().ravel() for p in self.run.timing.state_dict().values()]
        return {"mean": self.run.mean, "std": self.run.std, "mask": self.run.mask,
                "weights": np.concatenate(params) if params else None}


def fit(task):
    threads = os.environ.get(WORKER_THREADS_ENV)  # set by the grid's worker: bound intra-op threads
    if threads:
        torch.set_num_threads(int(threads))
    cfg = training_config(task.config)
    work = task.work_dir
    resume = bool(work is not None and (work / "checkpoints").is_dir())
    run = train_pipeline(task.train, task.calib, cfg, out=work, resume=resume, progress=False, log=task.log,
                         target_mask=task.target_mask)
    return TorchFitted(run)
