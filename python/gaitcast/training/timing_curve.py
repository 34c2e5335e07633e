"""How the timing predictor's phase error falls with the training budget (docs/model.md).

    python -m gaitcast.training.timing_curve --data DIR --test S06 --max-windows 60 --epochs 6

Trains step 1 alone on every subject but `--test` (default config, patience off) and, after each
epoch, scores the circular phase error on up to 100 evenly spaced windows of each test recording:
start/end MAE (cycles; a constant guess scores 0.25), the 90th percentile and the share within
±0.05 of the start and end errors pooled (the size of step 2's targeted augmentation).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from gaitcast.data import load_dataset
from gaitcast.training import pipeline as pl, steps as St
from gaitcast.training.config import load_config
from gaitcast.training.loop import fit


def circular_error(p, t) -> np.ndarray:
    return np.abs((np.asarray(p) - np.asarray(t) + 0.5) % 1.0 - 0.5)


def curve(ds, test: str, max_windows: int, epochs: int, batch_size: int = 512, threads: int = 1) -> list[dict]:
    import torch  # deferred: torch (train extra)


    cfg = load_config(overrides={"data": {"max_windows": max_windows}, "timing": {"epochs": epochs, "patience": 0},
                                 "optim": {"batch_size": batch_size, "threads": threads}})
    torch.set_num_threads(threads)
    vf = float(cfg["data"]["val_fraction"])
    train = ds.select(subjects=[s for s in ds.subjects() if s != test])
    tr, _ = pl.dataset_windowset(train, cfg, "train", vf, max_windows)
    va, _ = pl.dataset_windowset(train, cfg, "val", vf, max_windows)
    te, _ = pl.dataset_windowset(ds.select(subjects=[test]), cfg, "all", 0.0, 100)
    per_epoch = len(St.epoch_batches(len(tr), batch_size, None, False))
    rows: list[dict] = []
    t0 = time.monotonic()

    def val(model):  # the step's own validation loss, plus the test errors of this epoch's weights
        v = St.mean_loss(model, St.timing_loss, St._TimingBatcher(va), len(va))
        ph = St.predict_phases(model, te)
        es, ee = circular_error(ph[:, 0], te.phase_start), circular_error(ph[:, 1], te.phase_end)
        both = np.concatenate([es, ee])
        rows.append({"epoch": len(rows) + 1, "steps": (len(rows) + 1) * per_epoch, "train_windows": len(tr),
                     "test_windows": len(te), "start_mae": float(es.mean()), "end_mae": float(ee.mean()),
                     "p90": float(np.quantile(both, 0.9)), "within_005": float(np.mean(both <= 0.05)),
                     "val_loss": v, "seconds": time.monotonic() - t0})
        return v

    torch.manual_seed(int(cfg["optim"]["seed"]))
    model = St.TimingPredictor(tr.channels, tr.length)

    fit(model, St.step_spec(cfg, "timing"), lambda rng: St.epoch_batches(len(tr), batch_size, rng),
        St._TimingBatcher(tr), val, St.timing_loss, progress=False)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gaitcast.training.timing_curve", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--test", required=True, help="held-out subject")
    ap.add_argument("--max-windows", type=int, default=60, help="windows per recording (0 = all)")
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--batch-size", type=int, default=512)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)

    rows = curve(load_dataset(a.data), a.test, a.max_windows, a.epochs, a.batch_size, a.threads)
    print(f"training windows {rows[0]['train_windows']}, test windows {rows[0]['test_windows']}, "
          f"batch {a.batch_size}")
    print("| epoch | optimizer steps | start MAE | end MAE | p90 | within ±0.05 | val loss |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['epoch']} | {r['steps']} | {r['start_mae']:.3f} | {r['end_mae']:.3f} | {r['p90']:.3f} | "
              f"{r['within_005']:.2f} | {r['val_loss']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
