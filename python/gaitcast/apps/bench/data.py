"""`gaitcast bench data`: the two data goals, measured on one core.

- masks: activation masks for 3 minutes of 8-channel 1200 Hz EMG (filter + rectify, detect, labels,
  principal mask) -- goal <= 1 s; ratio = goal / measured.
- synth: generation speed -- goal >= 50x real time; ratio = measured / goal.
- learnability: R2 of a ridge baseline on EMG envelopes (not a speed figure; a sanity check).
"""
from __future__ import annotations

import time

from gaitcast.apps.bench._common import add_json_arg, pin_one_core, write_json
from gaitcast.data import detect_activation, gait_labels, principal_mask
from gaitcast.evaluation.learnability import ridge_r2
from gaitcast.data.masks import rectified
from gaitcast.data.synth import generate


def register(sub) -> None:
    p = sub.add_parser("data", help="activation masks (3 min, 8 ch, 1200 Hz) and synthetic generation speed")
    p.add_argument("--repeat", type=int, default=3, help="best of N runs")
    add_json_arg(p)
    p.set_defaults(func=_run)


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _run(args) -> int:
    pin_one_core()
    rec = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=180.0, seed=0)[0]

    def masks():
        lab = gait_labels(rec)
        act = detect_activation(rectified(rec), rec.emg_fs, "mean")
        return principal_mask(act, lab.boundaries, valid=lab.valid)

    t_mask = _best(masks, args.repeat)
    gen_s = 60.0
    t_gen = _best(lambda: generate(subjects=1, speeds=(3.0,), trials=1, duration_s=gen_s, seed=1), args.repeat)
    speed = gen_s / t_gen
    fig = {"mask_3min_8ch_1200hz_s": round(t_mask, 4), "mask_goal_s": 1.0, "mask_ratio": round(1.0 / t_mask, 2),
           "synth_x_realtime": round(speed, 1), "synth_goal_x": 50.0, "synth_ratio": round(speed / 50.0, 2),
           "cores": 1}

    small = generate(subjects=3, speeds=(3.0,), trials=2, duration_s=20, seed=0)
    r2 = [ridge_r2(*small.select(subjects=[s]).recordings) for s in small.subjects()]
    fig["learnability_ridge_r2"] = [round(a, 3) for a, _ in r2]
    fig["learnability_ridge_rmse_deg"] = [round(b, 2) for _, b in r2]
    print(f"masks, 3 min x 8 ch x 1200 Hz: {t_mask:.3f} s (goal <= 1 s; {fig['mask_ratio']}x under the goal)")
    print(f"synthetic generation: {speed:.0f}x real time (goal >= 50x; ratio {fig['synth_ratio']})")
    print("learnability (ridge on causal envelopes, small default, trial 1 -> trial 2, per subject): "
          f"R2 {fig['learnability_ridge_r2']}, RMSE {fig['learnability_ridge_rmse_deg']} deg")
    write_json(args.json, fig)
    return 0
