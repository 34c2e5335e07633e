"""Would switch S (selection on the validation angle RMSE) have picked another epoch? For every
finished unit of EXP, the epoch each criterion selects in steps 2 (main) and 3 (finetune), read from
the per-epoch metrics every step records (`val_loss` and `val_angle_rmse`, docs/model.md):

    python experiments/selection_check.py EXP

A row without S selected on the loss; where both criteria pick the same epoch, S would have
trained, selected and scored exactly the same model (same seed, same data, deterministic CPU).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from gaitcast.evaluation.store import Store


def selected(csv_path: Path) -> tuple[int, int, float] | None:
    """(epoch by loss, epoch by angle RMSE, angle RMSE of the loss-selected epoch minus the best)."""
    if not csv_path.is_file():
        return None
    with open(csv_path) as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "val_angle_rmse" not in rows[0]:
        return None
    loss = np.array([float(r["val_loss"]) for r in rows])
    rmse = np.array([float(r["val_angle_rmse"]) for r in rows])
    a, b = int(np.argmin(loss)), int(np.argmin(rmse))
    return a + 1, b + 1, float(rmse[a] - rmse[b])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("exp", type=Path)
    a = ap.parse_args(argv)
    print("| row | target | seed | step | epoch by loss | epoch by angle RMSE | RMSE cost of the loss's choice (deg) |")
    print("|---|---|---|---|---|---|---|")
    same = total = 0
    for cell, c in sorted(Store(a.exp).done_units(), key=lambda x: (x[1]["model"], x[1]["variant"], x[1]["target"])):
        if c["model"] != "proposed" or "S" in c["variant"]:
            continue
        for step in ("main", "finetune"):
            s = selected(cell / "work" / "metrics" / f"{step}.csv")
            if s is None:
                continue
            total += 1
            same += s[0] == s[1]
            print(f"| proposed {c['variant']} | {c['target']} | {c['seed']} | {step} | {s[0]} | {s[1]} | {s[2]:.3f} |")
    print(f"\n{same} of {total} steps: both criteria select the same epoch")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
