"""Entry points for other parts of gaitcast (the evaluation grid) into training.

`fit_for_evaluation(task)` trains one grid cell (gaitcast.evaluation.models.FitTask) with
`train_pipeline` and returns an object with `predict(rec, starts) -> dict` and `state() -> dict`.
"""
from __future__ import annotations

from gaitcast.training.config import load_config
from gaitcast.training.run import predict, train_pipeline, TrainedRun, load_run  # noqa: F401

__all__ = ["fit_for_evaluation", "config_for_cell", "train_pipeline", "predict", "load_run", "TrainedRun"]


def config_for_cell(cell: dict) -> dict:
    """A resolved training config from a grid cell's keys (model, variant, threshold, seed, epochs,
    window_s/stride_s/horizon_s, and `train`: extra overrides as {"table": {...}} or {"table.key": v})."""
    over: dict = {"model": {}, "data": {}, "optim": {}}
    name = str(cell.get("model", "proposed")).lower()
    over["model"]["name"] = "stcnn" if name == "baseline" else name
    v = cell.get("variant")
    if name == "proposed" and v not in (None, "-"):
        over["model"]["variant"] = "none" if str(v).lower() == "none" else ",".join(str(v).upper())
    thr = cell.get("threshold")
    if thr not in (None, "-"):
        over["data"]["threshold"] = str(thr).lower()
    for k in ("window_s", "stride_s", "horizon_s"):
        if cell.get(k) is not None:
            over["data"][k] = float(cell[k])
    if cell.get("seed") is not None:
        over["optim"]["seed"] = int(cell["seed"])
    if cell.get("epochs") is not None:
        over["main"] = {"epochs": int(cell["epochs"])}
        over["timing"] = {"epochs": int(cell["epochs"])}
    for key, val in (cell.get("train") or {}).items():
        if isinstance(val, dict):
            over.setdefault(key, {}).update(val)
        else:
            table, _, k = str(key).partition(".")
            over.setdefault(table, {})[k] = val
    return load_config(overrides={t: d for t, d in over.items() if d})


class _Fitted:
    def __init__(self, run: TrainedRun):
        self.run = run

    def predict(self, rec, starts) -> dict:
        p = predict(self.run, rec, starts)
        return {k: p[k] for k in ("angle", "pattern", "mu", "sigma") if k in p}

    def state(self) -> dict:
        return {"steps": self.run.steps, "target": self.run.target,
                "model": self.run.config["model"], "threshold": self.run.config["data"]["threshold"]}


def fit_for_evaluation(task) -> _Fitted:
    cfg = config_for_cell(task.config)
    run = train_pipeline(task.train, task.calib, cfg, out=task.work_dir, resume=task.work_dir is not None,
                         progress=False, log=task.log, target_mask=task.target_mask)
    return _Fitted(run)
