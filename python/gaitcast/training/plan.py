"""What `gaitcast train --dry-run` prints: the steps a config would run on the given recordings,
without training."""
from __future__ import annotations


import numpy as np

from gaitcast.data.windows import window_starts
from gaitcast.training import pipeline as pl
from gaitcast.training.config import load_config, model_name, validate, window_spec
from gaitcast.training.models import Variant
from gaitcast.training.steps import epoch_batches


def plan(train_recordings, calib_recordings=(), config: dict | None = None) -> dict:
    """What `train_pipeline` would do, without preprocessing or training: subjects, recordings,
    windows per step (the same labels, validation split and `data.max_windows` cap), batches per
    epoch, epochs and optimizer steps at most. Cheap (labels only), for `gaitcast train --dry-run`."""
    cfg = config if config is not None else load_config()
    validate(cfg)
    train_recordings, calib_recordings = list(train_recordings), list(calib_recordings or ())
    channels, fs = pl.check_compatible(train_recordings + calib_recordings)
    spec = window_spec(cfg)
    L, _, H = spec.samples(fs)
    d = cfg["data"]
    vf, cap = float(d["val_fraction"]), int(d["max_windows"])

    def count(recs, which, frac, angle_only_ok=False):
        n = 0
        for r in recs:
            lab = pl.prepare_labels(r, angle_only_ok)
            st = window_starts(r.emg.shape[0], fs, spec, lab.valid)
            if which != "all":
                tr, va = pl.split_starts(st, r.emg.shape[0], L, H, frac)
                st = tr if which == "train" else va
            n += pl.thin(np.arange(st.size), cap).size
        return n

    name = model_name(cfg)
    bs = int(cfg["optim"]["batch_size"])
    n_tr, n_va = count(train_recordings, "train", vf), count(train_recordings, "val", vf)
    uses_c = name == "proposed" and Variant.parse(cfg["model"]["variant"]).C
    steps, notes = {}, []

    def step(key, n_train, n_val, epochs):
        nb = len(epoch_batches(n_train, bs, None, False)) if n_train else 0
        steps[key] = {"train_windows": n_train, "val_windows": n_val, "batches_per_epoch": nb,
                      "epochs": epochs, "optimizer_steps_max": nb * epochs}
    if uses_c:
        step("timing", n_tr, n_va, int(cfg["timing"]["epochs"]))
    step("main", n_tr, n_va, int(cfg["main"]["epochs"]))
    if calib_recordings and int(cfg["finetune"]["epochs"]) > 0:
        if name == "adabn":
            L_, S, _ = spec.samples(fs)
            n = sum(max(0, (r.emg.shape[0] - L_) // S + 1) for r in calib_recordings)
            steps["finetune"] = {"adabn_windows": n}
        elif (cycles := sum(pl.prepare_labels(r, True).n_cycles for r in calib_recordings)) < \
                (need := int(cfg["finetune"]["min_cycles"])):
            steps["finetune"] = {"skipped": True, "cycles": cycles, "min_cycles": need}
            notes.append(f"finetune: the calibration part holds {cycles} complete gait cycle(s), fewer than "
                         f"finetune.min_cycles = {need}; step 3 would be skipped and the offline model kept")
        else:
            c_tr = count(calib_recordings, "train", vf, True)
            c_va = count(calib_recordings, "val", vf, True)
            if c_tr < 2:
                c_tr, c_va = count(calib_recordings, "all", 0.0, True), 0
            step("finetune", c_tr, c_va, int(cfg["finetune"]["epochs"]))
    few = [k for k in ("timing", "main") if k in steps and steps[k]["optimizer_steps_max"] < 30]
    return {"model": name, "variant": str(cfg["model"]["variant"]) if name == "proposed" else None,
            "channels": list(channels), "fs": fs, "window": {"length": L, "horizon": H},
            "subjects": list(dict.fromkeys(r.subject for r in train_recordings)),
            "training_recordings": len(train_recordings),
            "target": calib_recordings[0].subject if calib_recordings else None,
            "calibration_recordings": [r.key for r in calib_recordings],
            "batch_size": bs, "steps": steps,
            "warnings": [f"{k}: at most {steps[k]['optimizer_steps_max']} optimizer steps (batch {bs}); "
                         "a network is far from trained after so few (docs/model.md, \"AdaBN\" and "
                         "\"Timing predictor\")" for k in few] + notes}
