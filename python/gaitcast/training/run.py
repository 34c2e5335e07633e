"""The Python API of training and the run folder.

    run = train_pipeline(train_recordings, calib_recordings, config, out="runs/r1")
    pred = predict(run, recording)            # per-window angle (+ G, mu, sigma, phases)
    run = load_run("runs/r1")                 # what `gaitcast export` reads

Run folder layout (docs/model.md, "Run folder"):
    config.toml        fully resolved config          run.json      everything else as plain data:
    model.pt           final weights (state_dict)                    channels, fs, window spec, model
    model_offline.pt   weights after step 2                          name/variant, target, subjects,
    timing.pt          timing predictor (variant C)                  per-subject z-score stats, target
    filter.json        ChainDesign.to_dict()                         scaler, steps' results, versions
    masks.npz          per-subject principal masks + "__run__" (the mask the bundle uses)
    metrics/*.csv      per-epoch metrics per step     checkpoints/*.pt  resumable step checkpoints
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitcast.errors import ConfigError, DataError
from gaitcast.evaluation.protocols import slice_recording
from gaitcast.training import pipeline as pl
from gaitcast.training.config import load_config, model_name, to_toml, validate, window_spec
from gaitcast.training.models import build_model
from gaitcast.training.models.adabn import adapt_batchnorm
from gaitcast.training.pipeline import head
from gaitcast.training.steps import SOURCE_BN_WINDOWS, epoch_batches, train_main, train_timing
from gaitcast.training.run_folder import TrainedRun, fingerprint, save_run


def split_target(dataset, target: str, cfg: dict):
    """(training recordings, target calibration recordings, target test recordings). A target with
    one recording: its first `finetune.calib_fraction` calibrates; the test part starts one window +
    horizon after it (no test window holds a calibration sample, no calibration label lies in a test
    window), as the evaluation's one-recording protocol."""
    subjects = dataset.subjects()
    if target not in subjects:
        raise DataError(f"target subject {target!r} is not in the data; subjects: {subjects}")
    if len(subjects) < 2:
        raise DataError(f"only one subject ({subjects[0]}) in the data: training for a target needs at least "
                        "one other subject to train on; add subjects or train without --target")
    train = [r for r in dataset if r.subject != target]
    tgt = [r for r in dataset if r.subject == target]
    f = cfg["finetune"]
    if len(tgt) == 1:
        frac = float(f["calib_fraction"])
        if not 0 < frac < 1:
            raise ConfigError(f"finetune.calib_fraction must be in (0, 1), got {frac}")

        rec = tgt[0]
        calib = head(rec, frac)
        L, _, H = window_spec(cfg).samples(rec.emg_fs)
        start = calib.emg.shape[0] + L + H
        if start + L + H > rec.emg.shape[0]:
            raise DataError(f"target {target}: after its calibration part ({frac:g} of the recording) and a "
                            f"gap of one window + horizon, no test window is left; lower finetune.calib_fraction")
        return train, [calib], [slice_recording(rec, start, rec.emg.shape[0], "test")]
    k = int(f["calib_trials"])
    if not 1 <= k < len(tgt):
        raise ConfigError(f"finetune.calib_trials = {k}, but target {target} has {len(tgt)} recordings; "
                          f"use 1..{len(tgt) - 1}")
    return train, tgt[:k], tgt[k:]


def train_pipeline(train_recordings, calib_recordings=(), config: dict | None = None, out=None,
                   resume: bool = False, progress: bool = True, log=None, target_mask=None) -> TrainedRun:
    """Steps 1-3 on recordings: `train_recordings` (several subjects) for steps 1-2, the target's
    `calib_recordings` (one subject; may be empty) for step 3 and for its stats and mask.
    `target_mask` (bins, C) overrides the run's mask when the target brought no calibration data."""
    import torch  # deferred: torch (train extra)


    cfg = config if config is not None else load_config()
    validate(cfg)
    log = log or (lambda msg: None)
    train_recordings, calib_recordings = list(train_recordings), list(calib_recordings or ())
    if not train_recordings:
        raise DataError("no training recordings: training needs at least one subject besides the target")
    channels, fs = pl.check_compatible(train_recordings + calib_recordings)
    csub = sorted({r.subject for r in calib_recordings})
    if len(csub) > 1:
        raise DataError(f"calibration recordings must come from one target subject, got {csub}")
    target = csub[0] if csub else None
    if target is not None and any(r.subject == target for r in train_recordings):
        raise DataError(f"target subject {target} also appears in the training recordings; hold it out")
    threads = int(cfg["optim"]["threads"])
    if threads > 0:
        torch.set_num_threads(threads)
    spec = window_spec(cfg)
    L = spec.samples(fs)[0]
    design = pl.chain_design(cfg, fs)
    d = cfg["data"]
    out = Path(out) if out is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

        (out / "config.toml").write_text(to_toml(cfg))

    log(f"preprocessing {len(train_recordings)} training + {len(calib_recordings)} calibration recording(s)")
    tr_items = [pl.prepare(r, design) for r in train_recordings]
    ca_items = [pl.prepare(r, design, angle_only_ok=True) for r in calib_recordings]
    warns: list[str] = []
    no_cycle = [it.key for it in ca_items if not pl.has_cycles(it)]
    if no_cycle:
        warns.append(f"calibration recording(s) {', '.join(no_cycle)} hold no complete gait cycle: their "
                     "windows are labelled with the angle only (G, mu, sigma and phases are per-cycle "
                     "quantities), and they add nothing to the target's mask")
    stats = pl.subject_stats(tr_items + ca_items, fs)
    masks = pl.subject_masks(tr_items + ca_items, fs, d["threshold"].lower(), int(d["mask_bins"]))
    for it, r in zip(tr_items + ca_items, train_recordings + calib_recordings):
        pl.normalise(it, r, *stats[r.subject], design)
    subjects = list(dict.fromkeys([r.subject for r in train_recordings + calib_recordings]))
    train_subjects = list(dict.fromkeys(r.subject for r in train_recordings))
    if target in masks:
        run_mask, mask_source = masks[target], "calibration"
    else:
        run_mask = (np.asarray(target_mask, np.float64) if target_mask is not None else
                    np.mean(np.stack([masks[s] for s in train_subjects]), axis=0))
        mask_source = "given" if target_mask is not None else "training-average"
        if target is not None:
            warns.append(f"target {target}: no complete gait cycle in its calibration part, so its mask is "
                         f"the {'one passed in (target_mask)' if target_mask is not None else 'training subjects average'}")
    masks_t = torch.from_numpy(np.stack([masks.get(s, run_mask) for s in subjects]).astype(np.float32))
    vf, cap = float(d["val_fraction"]), int(d["max_windows"])
    train_ws = pl.build_windowset(tr_items, spec, fs, subjects, "train", vf, cap)
    val_ws = pl.build_windowset(tr_items, spec, fs, subjects, "val", vf, cap)
    if len(train_ws) < 2:
        raise DataError(f"only {len(train_ws)} training window(s) with labels: recordings are too short for "
                        f"{spec.window_s:g} s windows plus the validation split; use longer recordings or "
                        "lower data.val_fraction")
    name = model_name(cfg)
    torch.manual_seed(int(cfg["optim"]["seed"]))
    model = build_model(name, len(channels), L, cfg["model"]["variant"])
    steps: dict = {}
    timing = None
    bs = int(cfg["optim"]["batch_size"])
    if getattr(model, "activation_filter", False):
        log("step 1: timing predictor")
        timing, res = train_timing(train_ws, val_ws, cfg, out, resume, progress, log)
        steps["timing"] = _res(res, len(train_ws), bs)
    decouple = bool(getattr(model, "decouple", False))
    t = train_ws.targets(decouple).astype(np.float64)
    scaler = (t.mean(axis=0), np.maximum(t.std(axis=0), 1e-6))
    angle_scaler = (np.array([train_ws.angle.mean()]), np.array([max(float(train_ws.angle.std()), 1e-6)]))
    with torch.no_grad():
        model.target_mean.copy_(torch.from_numpy(scaler[0]))
        model.target_std.copy_(torch.from_numpy(scaler[1]))
    log(f"step 2: {name} ({cfg['model']['variant'] if name == 'proposed' else 'baseline'}) on "
        f"{len(train_ws)} windows, validating on {len(val_ws)}")
    steps["main"] = _res(train_main(model, train_ws, val_ws, masks_t, scaler, cfg, timing, out, resume,
                                    progress, "main", log, source_bn=name == "adabn",
                                    angle_scaler=angle_scaler), len(train_ws), bs)
    if name == "adabn":

        steps["main"]["bn_statistics"] = (f"exact, over {min(len(train_ws), SOURCE_BN_WINDOWS)} of the "
                                          f"{len(train_ws)} training windows")
    if out is not None:
        torch.save(model.state_dict(), out / "model_offline.pt")
    if ca_items and cfg["finetune"]["epochs"] > 0:
        if name == "adabn":
            seen = adapt_batchnorm(model, pl.unlabelled_batches(ca_items, spec, fs, bs))
            log(f"step 3: AdaBN statistics on all {seen} calibration windows of {target}")
            steps["finetune"] = {"adabn_windows": seen}
        else:
            steps["finetune"] = _finetune(model, ca_items, spec, fs, subjects, vf, cap, masks_t, scaler,
                                          angle_scaler, cfg, timing, out, resume, progress, log, target, warns)
    model.eval()
    for w in warns:
        log(f"warning: {w}")
    run = TrainedRun(cfg, channels, fs, spec, design, stats, masks, model, timing, target, run_mask, steps, out,
                     warns, mask_source)
    if out is not None:
        save_run(run, out, data_fingerprint=fingerprint(train_recordings + calib_recordings))
    return run


def _res(r, n_windows: int, batch_size: int) -> dict:
    per_epoch = len(epoch_batches(n_windows, batch_size, None, False))
    return {"best_val": r.best_val, "best_epoch": r.best_epoch + 1, "epochs_run": r.epochs_run,
            "stopped_early": r.stopped_early, "windows": n_windows, "schedule": r.schedule,
            "optimizer_steps": per_epoch * (r.best_epoch + 1), "optimizer_steps_run": per_epoch * r.epochs_run}


def _finetune(model, ca_items, spec, fs, subjects, vf, cap, masks_t, scaler, angle_scaler, cfg, timing, out,
              resume, progress, log, target, warns) -> dict:
    """Step 3 on the target's calibration windows. Windows inside complete gait cycles get the
    normal loss; a model whose labels need cycles (A: G/mu/sigma, B: true-phase mask slice, C: true
    phases) uses only those when there are any, else it trains on the angle alone
    (`steps.angle_only_loss`); angle-only models use every window with an angle label. With fewer than
    two labelled windows, or fewer complete gait cycles than `finetune.min_cycles`, step 3 is skipped
    (recorded), the offline model kept: fine-tuning on part of one cycle made nearly every model
    worse on the rest of the recording (docs/model.md, "Calibration without a complete gait cycle")."""

    cycles = sum(it.labels.n_cycles for it in ca_items if it.labels is not None)
    need = int(cfg["finetune"]["min_cycles"])
    if cycles < need:
        warns.append(f"target {target}: its calibration part holds {cycles} complete gait cycle(s), fewer than "
                     f"finetune.min_cycles = {need}; step 3 (fine-tuning) was skipped and the offline model "
                     "kept (record a longer calibration walk or raise finetune.calib_fraction; "
                     "finetune.min_cycles = 0 fine-tunes on what there is)")
        return {"skipped": True, "cycles": cycles, "min_cycles": need}
    cal_tr = pl.build_windowset(ca_items, spec, fs, subjects, "train", vf, cap)
    cal_va = pl.build_windowset(ca_items, spec, fs, subjects, "val", vf, cap)
    if len(cal_tr) < 2:
        cal_tr, cal_va = pl.build_windowset(ca_items, spec, fs, subjects, "all", 0.0, cap), cal_va.subset([])
    needs_cycles = any(bool(getattr(model, k, False)) for k in ("decouple", "predict_activation",
                                                                 "activation_filter"))
    labels = "cycles"
    angle_only = None
    if needs_cycles and not cal_tr.cycle_labelled.all():
        full = np.flatnonzero(cal_tr.cycle_labelled)
        if full.size >= 2:
            labels = f"cycles ({len(cal_tr) - full.size} window(s) outside complete cycles left out)"
            cal_tr = cal_tr.subset(full)
            cal_va = cal_va.subset(np.flatnonzero(cal_va.cycle_labelled))
        else:
            labels, angle_only = "angle only (no complete gait cycle)", angle_scaler
    elif not cal_tr.cycle_labelled.all():
        labels = "angle (windows outside complete cycles included)"
    if len(cal_tr) < 2:
        warns.append(f"target {target}: its calibration part has {len(cal_tr)} labelled window(s); step 3 "
                     "(fine-tuning) was skipped and the offline model kept (raise finetune.calib_fraction "
                     "or record a longer calibration)")
        return {"skipped": True, "windows": len(cal_tr)}
    log(f"step 3: fine-tuning on {len(cal_tr)} calibration windows of {target} (labels: {labels})")
    res = train_main(model, cal_tr, cal_va, masks_t, scaler, cfg, timing, out, resume, progress, "finetune",
                     log, angle_only=angle_only, angle_scaler=angle_scaler)
    return dict(_res(res, len(cal_tr), int(cfg["optim"]["batch_size"])), labels=labels)
