"""Why a model wins or loses: facts read back from a finished experiment's units.

- `convergence`: per model, the training steps' best epoch against the epochs run (from each
  torch unit's run.json). A best epoch equal to the last one means validation was still improving
  when the budget ran out: the model is under-trained.
- `timing_errors`: for units using the activation filter, the timing predictor's phase error on the
  fold's test windows (circular mean absolute error in gait cycles; guessing gives 0.25). The filter
  cuts the mask slice at these phases, so a large error means the filter multiplies the EMG by the
  wrong part of the mask.
"""
from __future__ import annotations

import json

import numpy as np

from gaitcast.evaluation.store import Store
from gaitcast.data.labels import gait_labels
from gaitcast.data.windows import window_starts
from gaitcast.evaluation import cell
from gaitcast.training.predict import predict
from gaitcast.training.run_folder import load_run


def convergence(store: Store) -> dict:
    """{model label: {step: {"units", "at_last_epoch", "best_val_mean"}}}."""
    out: dict = {}
    for d, cfg in store.done_units():
        p = d / "work" / "run.json"
        if not p.exists():
            continue
        steps = json.loads(p.read_text()).get("steps", {})
        name = cfg["model"] if cfg["model"] != "proposed" else f"proposed {cfg['variant']}"
        for step, r in steps.items():
            if "best_epoch" not in r:
                continue
            s = out.setdefault(name, {}).setdefault(step, {"units": 0, "at_last_epoch": 0, "best_val": []})
            s["units"] += 1
            s["at_last_epoch"] += int(r["best_epoch"] >= r["epochs_run"])
            s["best_val"].append(r["best_val"])
    for steps in out.values():
        for s in steps.values():
            s["best_val_mean"] = float(np.mean(s.pop("best_val")))
    return out


def pattern_spread(store: Store) -> dict:
    """{model label: (mean over units of RMSE(G), of std(true G))} for decoupled units: a G RMSE
    near the spread of G means the pattern head predicts little more than a constant."""
    acc: dict = {}
    for d, cfg in store.done_units():
        p = d / "predictions.npz"
        if not p.exists():
            continue
        z = store.predictions(d.name)
        if "pattern_pred" not in z:
            continue
        g, gp = z["pattern_true"], z["pattern_pred"]
        name = f"proposed {cfg['variant']}" if cfg["model"] == "proposed" else cfg["model"]
        a = acc.setdefault(name, ([], []))
        a[0].append(float(np.sqrt(np.mean((g - gp) ** 2))))
        a[1].append(float(np.std(g)))
    return {k: (float(np.mean(v[0])), float(np.mean(v[1]))) for k, v in acc.items()}


def circular_mae(pred, true) -> float:
    d = (np.asarray(pred) - np.asarray(true) + 0.5) % 1.0 - 0.5
    return float(np.mean(np.abs(d)))


def timing_errors(store: Store, limit: int | None = None) -> dict:
    """{fold: {"model", "variant", "k", "start_mae", "end_mae", "n"}} for activation-filter units."""
    out = {}
    for d, cfg in store.done_units():
        if cfg["model"] != "proposed" or "C" not in cfg["variant"] or not (d / "work" / "timing.pt").exists():
            continue
        run = load_run(d / "work")
        split = cell.split_of(cell.load(cfg["data"], cfg.get("format")), cfg)
        spec = cell.spec_of(cfg)
        ps, pe, ts, te = [], [], [], []
        for rec in split.test:
            lab = gait_labels(rec)
            L, _, _ = spec.samples(rec.emg_fs)
            s = window_starts(rec.emg.shape[0], rec.emg_fs, spec, lab.valid)
            if s.size == 0:
                continue
            pr = predict(run, rec, s)
            ps.append(pr["phase_start"]); pe.append(pr["phase_end"])
            ts.append(lab.phase[s]); te.append(lab.phase[s + L - 1])
        if ps:
            out[f"{cfg['fold']} {cfg['variant']} k={cfg['target_trials']} {cfg['threshold']}"] = {
                "start_mae": circular_mae(np.concatenate(ps), np.concatenate(ts)),
                "end_mae": circular_mae(np.concatenate(pe), np.concatenate(te)), "n": int(sum(map(len, ps)))}
        if limit and len(out) >= limit:
            break
    return out


def markdown(store: Store, timing_limit: int | None = None) -> str:
    lines = ["Training convergence (from each unit's run.json: units whose best validation epoch was the "
             "last epoch run, i.e. still improving when the budget ended):", "",
             "| model | step | units | best epoch = last epoch | mean best validation loss |", "|---|---|---|---|---|"]
    for name, steps in sorted(convergence(store).items()):
        for step, s in steps.items():
            lines.append(f"| {name} | {step} | {s['units']} | {s['at_last_epoch']} | {s['best_val_mean']:.3f} |")
    ps = pattern_spread(store)
    if ps:
        lines += ["", "Pattern head (decoupled units): RMSE of G against the spread (std) of the true G on the same "
                  "test windows, means over units:", "", "| model | G RMSE | std of true G |", "|---|---|---|"]
        lines += [f"| {k} | {a:.3f} | {b:.3f} |" for k, (a, b) in sorted(ps.items())]
    te = timing_errors(store, timing_limit)
    if te:
        lines += ["", "Timing predictor on the test windows (circular mean absolute phase error in gait cycles; "
                  "a constant guess scores 0.25):", "", "| unit | start phase MAE | end phase MAE | windows |",
                  "|---|---|---|---|"]
        for k, v in te.items():
            lines.append(f"| {k} | {v['start_mae']:.3f} | {v['end_mae']:.3f} | {v['n']} |")
        allv = [v["end_mae"] for v in te.values()]
        lines += ["", f"Mean end-phase error over these units: {np.mean(allv):.3f} cycles."]
    return "\n".join(lines)
