"""One unit of the grid: fit one model on one fold's training data, predict its test part, score.

`execute(unit)` runs anywhere (this process, a pool worker, a Dask worker): it needs only the unit's
resolved config, loads the dataset itself (cached per process) and returns plain data, never raising
for a failure of the model (the traceback comes back in the result instead).
"""
from __future__ import annotations

import time
import traceback
from pathlib import Path

import numpy as np

from gaitcast.data.labels import gait_labels
from gaitcast.data.windows import WindowSpec, window_starts
from gaitcast.errors import DataError
from gaitcast import metrics
from gaitcast.evaluation import protocols
from gaitcast.evaluation.models import FitTask, resolve, uses_mask
from gaitcast.data import load_dataset
from gaitcast.data.masks import subject_mask
import hashlib

EXTREMA_FRACTION = 0.05  # "near a peak/valley": within 5 % of the cycle's duration of it

_DATA_CACHE: dict = {}


def load(path: str, fmt: str | None, options: dict | None = None):
    """The dataset at `path`, loaded once per process."""
    key = (str(path), fmt, tuple(sorted((options or {}).items())))
    if key not in _DATA_CACHE:
        _DATA_CACHE.clear()  # one dataset per worker at a time: bounded memory
        _DATA_CACHE[key] = load_dataset(path, format=fmt, **(options or {}))
    return _DATA_CACHE[key]


def spec_of(u: dict) -> WindowSpec:
    return WindowSpec(u["window_s"], u["stride_s"], u["horizon_s"])


def split_of(ds, u: dict) -> protocols.Split:
    splits = protocols.make_splits(ds, u["protocol"], k=u["target_trials"], targets=[u["target"]],
                                   calib_fraction=u["calib_fraction"], folds=u.get("folds"),
                                   spec=spec_of(u), gap_s=u.get("gap_s"))
    for s in splits:
        if s.fold == u["fold"]:
            return s
    raise DataError(f"fold {u['fold']} does not exist in this dataset any more; delete the experiment "
                    "folder or use a new one")


def target_mask(split: protocols.Split, threshold: str):
    """The target's principal activation mask and where it came from. With calibration data, or
    with its trials in training (the paper's protocol), it is the target's own; without (k = 0) it is
    the average of the training subjects' masks."""
    own = [r for r in split.train if r.subject == split.target]
    if own:  # the paper's protocol: the target's trials are training data, and so is its mask
        try:
            return subject_mask(own, threshold), "target trials in training"
        except DataError:
            pass
    if split.calib:
        try:
            return subject_mask(split.calib, threshold), "calibration"
        except DataError:  # a calibration part too short for one complete gait cycle
            fallback = "training-average (calibration part has no complete gait cycle)"
    else:
        fallback = "training-average"
    by_subject: dict = {}
    for r in split.train:
        by_subject.setdefault(r.subject, []).append(r)
    masks = [subject_mask(rs, threshold) for rs in by_subject.values()]
    return np.nanmean(np.stack(masks), axis=0), fallback


def extrema_flags(lab, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which label samples lie near a cycle's flexion peak / extension valley."""
    near_p = np.zeros(idx.size, bool)
    near_v = np.zeros(idx.size, bool)
    x = lab.angle
    for s, e in lab.cycles:
        tol = EXTREMA_FRACTION * (e - s)
        seg = x[s:e]
        p, v = s + int(np.argmax(seg)), s + int(np.argmin(seg))
        near_p |= np.abs(idx - p) <= tol
        near_v |= np.abs(idx - v) <= tol
    return near_p, near_v & ~near_p


def predict_split(fitted, split: protocols.Split, spec: WindowSpec) -> dict:
    """Predictions and truth for every valid test window of the split, concatenated."""
    cols = {k: [] for k in ("rec", "label_index", "speed", "angle_true", "angle_pred", "pattern_true",
                            "pattern_pred", "mu_true", "mu_pred", "sigma_true", "sigma_pred",
                            "near_peak", "near_valley")}
    has_comp = True
    for i, rec in enumerate(split.test):
        lab = gait_labels(rec)
        L, _, H = spec.samples(rec.emg_fs)
        starts = window_starts(rec.emg.shape[0], rec.emg_fs, spec, lab.valid)
        if starts.size == 0:
            continue
        out = fitted.predict(rec, starts)
        idx = starts + L - 1 + H
        ang = np.asarray(out["angle"], np.float64).reshape(-1)
        if ang.size != starts.size:
            raise DataError(f"model returned {ang.size} predictions for {starts.size} windows of {rec.key}")
        cols["rec"].append(np.full(idx.size, i))
        cols["label_index"].append(idx)
        cols["speed"].append(np.full(idx.size, np.nan if rec.speed_kmh is None else rec.speed_kmh))
        cols["angle_true"].append(lab.angle[idx])
        cols["angle_pred"].append(ang)
        for c in ("pattern", "mu", "sigma"):
            cols[f"{c}_true"].append(getattr(lab, c)[idx])
            if out.get(c) is None:
                has_comp = False
            else:
                cols[f"{c}_pred"].append(np.asarray(out[c], np.float64).reshape(-1))
        p, v = extrema_flags(lab, idx)
        cols["near_peak"].append(p)
        cols["near_valley"].append(v)
    if not cols["rec"]:
        raise DataError(f"fold {split.fold}: the test part has no window with a valid label")
    res = {k: np.concatenate(v) for k, v in cols.items() if v}
    if not has_comp:
        for c in ("pattern", "mu", "sigma"):
            res.pop(f"{c}_pred", None)
    res["test_keys"] = np.asarray([r.key for r in split.test])
    return res


def score(pred: dict) -> dict:
    """The fold's metrics: overall, per speed, per component, near peaks/valleys/elsewhere."""
    y, p = pred["angle_true"], pred["angle_pred"]
    out = metrics.scores(y, p)
    comp = {c: pred.get(f"{c}_pred") for c in ("pattern", "mu", "sigma")}
    out.update(metrics.component_errors({c: pred[f"{c}_true"] for c in comp}, comp))
    per_speed = {}
    for sp in np.unique(pred["speed"]):
        m = (pred["speed"] == sp) if np.isfinite(sp) else ~np.isfinite(pred["speed"])
        if m.sum() >= 2 and np.ptp(y[m]) > 0:
            per_speed["all" if not np.isfinite(sp) else f"{sp:g}"] = metrics.scores(y[m], p[m])
    out["per_speed"] = per_speed
    rest = ~(pred["near_peak"] | pred["near_valley"])
    out["extrema"] = {name: (metrics.rmse(y[m], p[m]) if m.any() else None)
                      for name, m in (("peak", pred["near_peak"]), ("valley", pred["near_valley"]),
                                      ("elsewhere", rest))}
    return out


def state_digest(fitted, mask) -> str | None:
    """SHA-256 of everything the model learnt (its `state()`) and the mask it was given: two runs
    with the same digest fitted the same thing (the leakage test compares them)."""
    state = getattr(fitted, "state", None)
    if state is None:
        return None
    h = hashlib.sha256()
    items = dict(state())
    items["__mask__"] = mask
    for k in sorted(items):
        v = items[k]
        h.update(k.encode())
        h.update(np.ascontiguousarray(np.asarray(v, dtype=np.float64)).tobytes() if v is not None else b"none")
    return h.hexdigest()[:16]


def execute(u: dict, work_dir: str | None = None) -> dict:
    """Run one unit; returns {"ok", "metrics", "predictions", "seconds", "mask_source", "error"}."""
    t0 = time.perf_counter()
    logs: list[str] = []
    try:
        ds = load(u["data"], u.get("format"), u.get("data_options"))
        split = split_of(ds, u)
        mask, source = (None, None)
        if uses_mask(u["model"], u["variant"]):
            mask, source = target_mask(split, u["threshold"])
        fit = resolve(u["model"])
        task = FitTask(split.train, split.calib, dict(u), mask, source,
                       Path(work_dir) if work_dir else None, logs.append)
        fitted = fit(task)
        pred = predict_split(fitted, split, spec_of(u))
        return {"ok": True, "metrics": score(pred), "predictions": pred, "mask_source": source,
                "state_digest": state_digest(fitted, mask),
                "n_train": len(split.train), "n_calib": len(split.calib), "log": logs,
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # a failed cell is reported, the grid goes on
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(),
                "log": logs, "seconds": time.perf_counter() - t0}
