"""What step 3 (fine-tuning on the target's calibration part) bought, unit by unit:

    python experiments/finetune_gain.py EXP [--models proposed,baseline] [--target 8A] [--k 3]

For each finished torch unit in EXP/cells whose run folder keeps `model_offline.pt` (the weights
after step 2), the test RMSE of those offline weights, scored exactly as the unit scored its own
(same split, windows and target statistics), beside the unit's stored RMSE. Prints, per model and
variant and then over all units, the mean of each and on how many units fine-tuning made it
worse, then every unit of `--target`. Units whose step 3 was skipped score the same twice (a check
on the scoring).
"""
from __future__ import annotations

import argparse
import json
import os
from collections import defaultdict
from pathlib import Path

import numpy as np

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")


def offline_rmse(cell_dir: Path, cfg: dict, datasets: dict) -> float:
    import torch

    from gaitcast.evaluation import cell
    from gaitcast.training.predict import predict
    from gaitcast.training.run_folder import load_run

    if cfg["data"] not in datasets:
        datasets[cfg["data"]] = cell.load(cfg["data"], cfg.get("format"))
    split = cell.split_of(datasets[cfg["data"]], cfg)
    run = load_run(cell_dir / "work")
    run.model.load_state_dict(torch.load(cell_dir / "work" / "model_offline.pt", weights_only=True))
    run.model.eval()

    class Offline:
        def predict(self, rec, starts):
            return predict(run, rec, starts)

    return float(cell.score(cell.predict_split(Offline(), split, cell.spec_of(cfg)))["rmse"])


def collect(exp: Path, models, k: int | None) -> list[dict]:
    from gaitcast.evaluation.store import Store

    rows, datasets = [], {}
    for d, c in Store(exp).done_units():
        if not (d / "work" / "model_offline.pt").is_file():
            continue
        if (models and c["model"] not in models) or (k is not None and c["target_trials"] != k):
            continue
        res = json.loads((d / "result.json").read_text())
        steps = json.loads((d / "work" / "run.json").read_text()).get("steps", {})
        rows.append({"model": c["model"], "variant": c["variant"], "seed": c["seed"], "target": c["target"],
                     "k": c["target_trials"], "finetuned": float(res["metrics"]["rmse"]),
                     "offline": offline_rmse(d, c, datasets),
                     "skipped": bool((steps.get("finetune") or {}).get("skipped"))})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("exp", type=Path)
    ap.add_argument("--models", default="", help="comma-separated (default: every torch model)")
    ap.add_argument("--target", help="also list every unit of this target")
    ap.add_argument("--k", type=int, help="only units with this many target trials")
    a = ap.parse_args(argv)
    rows = collect(a.exp, {m for m in a.models.split(",") if m}, a.k)
    if not rows:
        print(f"{a.exp}: no finished unit keeps model_offline.pt")
        return 1
    by = defaultdict(list)
    for r in rows:
        by[(r["model"], r["variant"], r["k"])].append(r)
    for (m, v, k), rs in sorted(by.items()):
        worse = sum(r["finetuned"] > r["offline"] for r in rs)
        print(f"{m} {v} k={k}: {len(rs)} units; RMSE fine-tuned {np.mean([r['finetuned'] for r in rs]):.2f}, "
              f"offline {np.mean([r['offline'] for r in rs]):.2f}; fine-tuning worse on {worse}, "
              f"step 3 skipped on {sum(r['skipped'] for r in rs)}")
    worse = sum(r["finetuned"] > r["offline"] for r in rows)
    print(f"all: {len(rows)} units; RMSE fine-tuned {np.mean([r['finetuned'] for r in rows]):.2f}, "
          f"offline {np.mean([r['offline'] for r in rows]):.2f}; fine-tuning worse on {worse}")
    if a.target:
        for r in sorted((r for r in rows if r["target"] == a.target), key=lambda r: (r["model"], r["variant"], r["seed"])):
            print(f"  {a.target} {r['model']} {r['variant']} seed {r['seed']}: fine-tuned {r['finetuned']:.2f}, "
                  f"offline {r['offline']:.2f}{' (step 3 skipped)' if r['skipped'] else ''}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
