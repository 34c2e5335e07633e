"""Per-seed figures behind the findings' seed and leave-one-out statements (docs/results.md tables
average a subject's seeds first, so they cannot show these):

    python experiments/seed_spread.py EXP [--rows baseline,proposed:ABC,proposed:AR] [--k 3]
                                          [--leave-out SUBJECT] [--reference baseline] [--seeds 0,1]

For each row: every subject's RMSE per seed, the mean over subjects of the seed-to-seed standard
deviation, and, leaving one subject out, the mean RMSE and the Wilcoxon test against the reference.
Reads the finished units in EXP/cells (config.json + result.json), nothing else.
"""
from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from gaitcast.metrics import paired_test
from gaitcast.evaluation.store import Store


def load(exp: Path, k: int, seeds=None) -> dict:
    rows = defaultdict(lambda: defaultdict(dict))   # (model, variant) -> subject -> seed -> rmse
    for cell, c in Store(exp).done_units():
        if c["target_trials"] != k or (seeds is not None and c["seed"] not in seeds):
            continue
        rmse = json.loads((cell / "result.json").read_text())["metrics"]["rmse"]
        rows[(c["model"], c["variant"])][c["target"]][c["seed"]] = rmse
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("exp", type=Path)
    ap.add_argument("--rows", default="baseline,proposed:ABC,proposed:AR")
    ap.add_argument("--k", type=int, default=3)
    ap.add_argument("--leave-out", default="8A")
    ap.add_argument("--reference", default="baseline")
    ap.add_argument("--seeds", help="only these seeds, e.g. 0 (default: all)")
    a = ap.parse_args(argv)
    data = load(a.exp, a.k, None if a.seeds is None else {int(x) for x in a.seeds.split(",")})
    keys = [(r.split(":")[0], r.split(":")[1] if ":" in r else "-") for r in a.rows.split(",")]
    ref = {s: float(np.mean(list(v.values()))) for s, v in data[(a.reference, "-")].items()}
    for key in keys:
        d = data.get(key)
        if not d:
            print(f"{key[0]} {key[1]}: no finished units at k = {a.k}")
            continue
        means = {s: float(np.mean(list(v.values()))) for s, v in d.items()}
        spread = np.mean([np.std(list(v.values())) for v in d.values()])
        kept = {s: m for s, m in means.items() if s != a.leave_out}
        t = paired_test(kept, {s: ref[s] for s in kept if s in ref})
        print(f"{key[0]} {key[1]}: {len(d)} subjects, seeds {sorted({x for v in d.values() for x in v})}; "
              f"mean {np.mean(list(means.values())):.2f}, seed-to-seed std {spread:.2f} (mean over subjects)")
        print(f"  {a.leave_out} per seed: " + ", ".join(f"{x}: {r:.1f}" for x, r in sorted(d.get(a.leave_out, {}).items())))
        wins = sum(1 for s_, m in kept.items() if s_ in ref and m < ref[s_])
        p = "-" if t["p"] is None else f"{t['p']:.3g}"
        print(f"  without {a.leave_out}: mean {np.mean(list(kept.values())):.2f}; vs {a.reference}: "
              f"p {p}, ahead on {wins} of {t['n']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
