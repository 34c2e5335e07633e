"""The epoch loop shared by the three training steps: Adam + cosine annealing (with warm restarts
every `cosine_period` epochs, the paper's, or one cosine over the step's whole run, `schedule =
"run"`, so a short run anneals to lr_min at its last optimizer step), early stopping on a validation loss, per-epoch CSV metrics, atomic checkpoints, --resume, NaN stop.

Determinism: given the seed, the shuffling generator, torch's RNG and the model start are fixed;
a checkpoint stores all of them, so a resumed run continues exactly where it stopped (CPU).
"""
from __future__ import annotations

import copy
import csv
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from gaitcast.errors import GaitcastError


class TrainingError(GaitcastError, RuntimeError):
    """Training cannot go on (e.g. the loss became NaN)."""


@dataclass
class StepSpec:
    name: str                         # "timing", "main", "finetune"
    epochs: int
    patience: int                     # 0 = never stop early
    lr: float
    betas: tuple
    weight_decay: float
    cosine_period: int
    lr_min: float
    seed: int
    schedule: str = "restarts"        # "restarts": cosine warm restarts per epoch; "run": one cosine per step


SCHEDULES = ("restarts", "run")


def run_cosine_lr(spec: StepSpec, t: int, total: int) -> float:
    """Learning rate at optimizer step t (0-based) of `total` for schedule "run": a half cosine from
    spec.lr at the first step to spec.lr_min at the last."""
    if total <= 1:
        return spec.lr_min if total == 1 else spec.lr
    return spec.lr_min + (spec.lr - spec.lr_min) * 0.5 * (1.0 + math.cos(math.pi * t / (total - 1)))


@dataclass
class StepResult:
    best_val: float
    best_epoch: int
    epochs_run: int
    stopped_early: bool
    history: list = field(default_factory=list)
    schedule: dict = field(default_factory=dict)   # what the learning rate did (run.json)


class Progress:
    """One status line per step on stderr: epoch, batch, loss and ETA (redrawn in place on a tty)."""

    def __init__(self, name: str, epochs: int, enabled: bool = True, stream=None):
        self.name, self.epochs, self.enabled = name, epochs, enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()
        self.done_batches = 0

    def batch(self, epoch: int, b: int, nb: int, loss: float, start_epoch: int) -> None:
        self.done_batches += 1
        if not (self.enabled and self.tty):
            return
        total = (self.epochs - start_epoch) * nb
        rate = (time.monotonic() - self.t0) / max(1, self.done_batches)
        eta = rate * max(0, total - self.done_batches)
        width = 20
        frac = b / max(1, nb)
        bar = "#" * int(frac * width) + "." * (width - int(frac * width))
        self.stream.write(f"\r{self.name} epoch {epoch + 1}/{self.epochs} [{bar}] {b}/{nb} "
                          f"loss {loss:.4f} ETA {int(eta // 60):02d}:{int(eta % 60):02d} ")
        self.stream.flush()

    def epoch(self, epoch: int, row: dict) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r")
        self.stream.write(f"{self.name} epoch {epoch + 1}/{self.epochs}: train {row['train_loss']:.4f} "
                          f"val {row['val_loss']:.4f} lr {row['lr']:.2e} ({row['seconds']:.1f} s)"
                          f"{' *' if row.get('best') else ''}\n")
        self.stream.flush()


def _atomic_save(obj, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def fit(model: torch.nn.Module, spec: StepSpec, epoch_indices: Callable, make_batch: Callable, val_loss: Callable,
        loss_fn: Callable, params=None, checkpoint: Path | None = None, metrics_csv: Path | None = None,
        resume: bool = False, progress: bool = True, log: Callable[[str], None] | None = None,
        tensorboard_dir: Path | None = None) -> StepResult:
    """Train `model` in place; on return it holds the best-validation weights.

    epoch_indices(rng) -> list of index arrays, one per batch of the epoch (rng: numpy Generator)
    make_batch(idx, rng) -> batch dict (with "n"); built lazily, one batch in memory at a time
    loss_fn(model, batch) -> (loss tensor, dict of float components)
    val_loss(model) -> float, or (float, dict of extra per-epoch columns); the float selects
    (model already in eval mode, no grad)
    """
    if spec.schedule not in SCHEDULES:
        raise ValueError(f"unknown schedule {spec.schedule!r}; use one of {SCHEDULES}")
    params = list(params if params is not None else model.parameters())
    opt = torch.optim.Adam(params, lr=spec.lr, betas=tuple(spec.betas), weight_decay=spec.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(opt, T_0=max(1, spec.cosine_period),
                                                                 eta_min=spec.lr_min)
    by_run = spec.schedule == "run"
    # batches per epoch do not depend on the shuffle, so a throwaway generator counts them
    per_epoch = len(epoch_indices(np.random.default_rng(0))) if by_run else 0
    total_steps = per_epoch * spec.epochs
    rng = np.random.default_rng(spec.seed)
    torch.manual_seed(spec.seed)
    start, best, best_epoch, bad, history = 0, math.inf, -1, 0, []
    best_state = copy.deepcopy(model.state_dict())
    if resume and checkpoint is not None and checkpoint.is_file():
        ck = torch.load(checkpoint, weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        rng.bit_generator.state = ck["numpy_rng"]
        torch.set_rng_state(ck["torch_rng"])
        start, best, best_epoch, bad = ck["epoch"] + 1, ck["best"], ck["best_epoch"], ck["bad"]
        best_state, history = ck["best_state"], ck["history"]
        if log:
            log(f"{spec.name}: resumed after epoch {start} (best val {best:.4f} at epoch {best_epoch + 1})")
        if ck.get("stopped_early") or start >= spec.epochs:  # nothing left to do for this step
            model.load_state_dict(best_state)
            return StepResult(best, best_epoch, start, ck.get("stopped_early", False), history,
                              schedule_record(spec, per_epoch))
    bar = Progress(spec.name, spec.epochs, progress)
    writer = None
    if tensorboard_dir is not None:
        try:  # optional: only when the tensorboard package is installed
            from torch.utils.tensorboard import SummaryWriter  # deferred: torch (train extra)

            writer = SummaryWriter(str(tensorboard_dir))
        except ImportError:
            writer = None
    stopped = False
    epoch = start - 1
    for epoch in range(start, spec.epochs):
        t0 = time.monotonic()
        model.train()
        total, count, comp_sum = 0.0, 0, {}
        batches = epoch_indices(rng)
        for b, idx in enumerate(batches):
            batch = make_batch(idx, rng)
            loss, comps = loss_fn(model, batch)
            if not torch.isfinite(loss):
                where = f"{spec.name} epoch {epoch + 1} batch {b + 1}"
                kept = (f"the last good checkpoint (after epoch {epoch}) is kept at {checkpoint}"
                        if checkpoint is not None and checkpoint.is_file() and epoch > 0
                        else "no epoch had finished, so there is no checkpoint")
                raise TrainingError(f"loss became {loss.item()} at {where}; {kept}. Lower optim.lr "
                                    "(e.g. --set optim.lr=0.0005) or check the data for extreme values, "
                                    "then run again (or --resume)")
            if by_run:  # the lr this step uses; the last step of the run gets lr_min
                for g in opt.param_groups:
                    g["lr"] = run_cosine_lr(spec, epoch * per_epoch + b, total_steps)
            step_lr = opt.param_groups[0]["lr"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            n = int(batch["n"])
            total += loss.item() * n
            count += n
            for k, v in comps.items():
                comp_sum[k] = comp_sum.get(k, 0.0) + v * n
            bar.batch(epoch, b + 1, len(batches), total / max(1, count), start)
        if not by_run:
            sched.step()
        model.eval()
        with torch.no_grad():
            v = val_loss(model)
        v, extra = (v if isinstance(v, tuple) else (v, {}))
        v = float(v)
        if not math.isfinite(v):
            raise TrainingError(f"{spec.name} epoch {epoch + 1}: validation loss is {v}; the model diverged. "
                                "Lower optim.lr and run again")
        improved = v < best
        if improved:
            best, best_epoch, bad = v, epoch, 0
            best_state = copy.deepcopy(model.state_dict())
        else:
            bad += 1
        row = {"epoch": epoch + 1, "train_loss": total / max(1, count), "val_loss": v,
               "lr": opt.param_groups[0]["lr"], "seconds": time.monotonic() - t0, "best": int(improved)}
        if by_run:  # the lr the epoch's last step used (restarts: the next epoch's, as before)
            row["lr"] = step_lr
        row.update(extra)
        row.update({k: s / max(1, count) for k, s in comp_sum.items()})
        history.append(row)
        bar.epoch(epoch, row)
        if metrics_csv is not None:
            _append_csv(metrics_csv, row)
        if writer is not None:
            for k, val in row.items():
                writer.add_scalar(f"{spec.name}/{k}", val, epoch + 1)
        stopped = spec.patience > 0 and bad >= spec.patience
        if checkpoint is not None:
            _atomic_save({"model": model.state_dict(), "optimizer": opt.state_dict(),
                          "scheduler": sched.state_dict(), "numpy_rng": rng.bit_generator.state,
                          "torch_rng": torch.get_rng_state(), "epoch": epoch, "best": best,
                          "best_epoch": best_epoch, "bad": bad, "best_state": best_state, "history": history,
                          "finished": stopped or epoch + 1 >= spec.epochs, "stopped_early": stopped},
                         checkpoint)
        if stopped:
            break
    if writer is not None:
        writer.close()
    model.load_state_dict(best_state)
    return StepResult(best, best_epoch, epoch + 1, stopped, history, schedule_record(spec, per_epoch))


def schedule_record(spec: StepSpec, per_epoch: int) -> dict:
    if spec.schedule == "run":
        return {"kind": "cosine over the run", "lr": spec.lr, "lr_min": spec.lr_min,
                "optimizer_steps": per_epoch * spec.epochs}
    return {"kind": "cosine warm restarts", "lr": spec.lr, "lr_min": spec.lr_min,
            "period_epochs": spec.cosine_period}


def _append_csv(path: Path, row: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.is_file()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
