"""From the store's finished units to EXP/results.json and EXP/results.csv (schema: docs/evaluation.md).

A results.json cell is one configuration (model, variant, target trials, threshold, seed) over all
its folds. Per-subject values are the mean over that subject's folds (one fold per subject in loso);
the cell's "mean (std)" is over subjects, as in the paper's tables.
"""
from __future__ import annotations

import csv
import math

import numpy as np

from gaitcast import metrics
from gaitcast.evaluation.grid import cell_key
from gaitcast.evaluation.store import Store

RESULTS_SCHEMA = 1
SCALARS = ("rmse", "nrmse", "r2", "mae", "pattern_rmse", "mu_rmse", "sigma_rmse")
CSV_COLUMNS = ("model", "variant", "target_trials", "threshold", "seed", "fold", "subject", "rmse", "nrmse",
               "r2", "mae", "pattern_rmse", "mu_rmse", "sigma_rmse", "n_windows", "peak_rmse", "valley_rmse",
               "elsewhere_rmse", "mask_source", "seconds", "hash")


def _mean(vals):
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def build(units: list[dict], store: Store, header: dict) -> tuple[dict, list[dict]]:
    groups: dict = {}
    for u in units:
        groups.setdefault(cell_key(u), []).append(u)
    cells, rows, failed = [], [], []
    for key, us in groups.items():
        model, variant, k, thr, seed = key
        by_subject: dict = {}
        n_done, n_failed, sources = 0, 0, set()
        for u in us:
            st = store.state(u["hash"])
            if st != "done":
                if st == "failed":
                    n_failed += 1
                    failed.append({"hash": u["hash"], "model": model, "variant": variant, "target_trials": k,
                                   "threshold": thr, "seed": seed, "fold": u["fold"],
                                   "error": (store.status(u["hash"]) or {}).get("error")})
                continue
            res = store.result(u["hash"])
            m = res["metrics"]
            n_done += 1
            if res.get("mask_source"):
                sources.add(res["mask_source"])
            by_subject.setdefault(u["target"], []).append(m)
            rows.append({"model": model, "variant": variant, "target_trials": k, "threshold": thr, "seed": seed,
                         "fold": u["fold"], "subject": u["target"], **{s: m.get(s) for s in SCALARS},
                         "n_windows": m["n_windows"], "peak_rmse": m["extrema"]["peak"],
                         "valley_rmse": m["extrema"]["valley"], "elsewhere_rmse": m["extrema"]["elsewhere"],
                         "mask_source": res.get("mask_source"), "seconds": res.get("seconds"),
                         "hash": u["hash"]})
        per_subject = {}
        for s, ms in by_subject.items():
            d = {name: _mean([m.get(name) for m in ms]) for name in SCALARS}
            d = {k2: v for k2, v in d.items() if v is not None}
            d["n_windows"] = int(sum(m["n_windows"] for m in ms))
            d["extrema"] = {r: _mean([m["extrema"][r] for m in ms]) for r in ("peak", "valley", "elsewhere")}
            speeds = sorted({sp for m in ms for sp in m.get("per_speed", {})})
            d["per_speed"] = {sp: {name: _mean([m["per_speed"][sp][name] for m in ms if sp in m["per_speed"]])
                                   for name in ("rmse", "nrmse", "r2", "mae")} for sp in speeds}
            per_subject[s] = d
        c = {"model": model, "variant": variant, "target_trials": k, "threshold": thr, "seed": seed,
             "n_folds": len(us), "n_done": n_done, "n_failed": n_failed,
             "n_pending": len(us) - n_done - n_failed,
             "mask_source": sorted(sources)[0] if len(sources) == 1 else (sorted(sources) or None)}
        for name in SCALARS:
            vals = [d.get(name) for d in per_subject.values()]
            if any(v is not None for v in vals):
                c[name] = metrics.mean_std(vals)
        c["extrema"] = {r: metrics.mean_std([d["extrema"][r] for d in per_subject.values()])
                        for r in ("peak", "valley", "elsewhere")}
        speeds = sorted({sp for d in per_subject.values() for sp in d["per_speed"]})
        c["per_speed"] = {sp: {name: metrics.mean_std([d["per_speed"][sp][name] for d in per_subject.values()
                                                        if sp in d["per_speed"]]) for name in ("rmse", "r2")}
                          for sp in speeds}
        c["per_subject"] = per_subject
        c["units"] = [u["hash"] for u in us]
        cells.append(c)
    _paired(cells, header.get("reference"))
    out = dict(header)
    out["schema"] = RESULTS_SCHEMA
    out["cells"] = cells
    out["failed"] = failed
    return out, rows


def _paired(cells: list[dict], reference: str | None) -> None:
    """Each cell's Wilcoxon test against the reference model at the same target trials and seed."""
    refs = {}
    for c in cells:  # with several variants of the reference model, the first one listed is the reference
        if c["model"] == reference:
            refs.setdefault((c["target_trials"], c["seed"]), c)
    for c in cells:
        r = refs.get((c["target_trials"], c["seed"]))
        if r is None or r is c:
            c["paired_vs_reference"] = None
            continue
        c["paired_vs_reference"] = {
            name: metrics.paired_test({s: d[name] for s, d in c["per_subject"].items() if name in d},
                                      {s: d[name] for s, d in r["per_subject"].items() if name in d})
            for name in ("rmse", "r2")}
        c["paired_vs_reference"]["reference"] = reference


def write_csv(path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})
