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

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaitcast.data.labels import angle_on_emg_timeline
from gaitcast.metrics import accuracy
from gaitcast.errors import BundleError, ConfigError, DataError
from gaitcast import dsp
from gaitcast.data.windows import WindowSpec, window_starts, window_view
from gaitcast.dsp import ChainDesign
from gaitcast.evaluation.protocols import slice_recording
from gaitcast.training import pipeline as pl
from gaitcast.training.config import load_config, model_name, to_toml, validate, window_spec
from gaitcast.training.masking import activation_filter, mask_slices
from gaitcast.training.models import Variant, build_model
from gaitcast.training.models.adabn import adapt_batchnorm
from gaitcast.training.models.proposed import GaitModelExport
from gaitcast.training.models.timing import TimingExport, TimingPredictor
from gaitcast.training.pipeline import head, pooled_stats
from gaitcast.training.steps import SOURCE_BN_WINDOWS, epoch_batches, train_main, train_timing
import gaitcast

RUN_SCHEMA = 1
RUN_MASK_KEY = "__run__"


@dataclass
class TrainedRun:
    config: dict
    channels: tuple[str, ...]
    fs: float
    spec: object                       # gaitcast.data.windows.WindowSpec
    design: object                     # gaitcast.dsp.ChainDesign
    stats: dict                        # subject -> (mean (C,), std (C,))
    masks: dict                        # subject -> (bins, C)
    model: object                      # torch module (eval mode)
    timing: object | None              # TimingPredictor or None
    target: str | None = None          # the fine-tuned subject, if any
    mask: np.ndarray | None = None     # the run's mask (target's, or training average)
    steps: dict = field(default_factory=dict)
    path: Path | None = None
    warnings: list = field(default_factory=list)   # what the run did differently from the usual steps
    mask_source: str | None = None     # where the run's mask came from: calibration, training-average, given

    @property
    def window_length(self) -> int:
        return self.spec.samples(self.fs)[0]

    @property
    def mean(self) -> np.ndarray:
        return self.stats_for(self.target)[0]

    @property
    def std(self) -> np.ndarray:
        return self.stats_for(self.target)[1]

    def stats_for(self, subject):
        if subject is not None and subject in self.stats:
            return self.stats[subject]
        return pooled_stats(self.stats)

    def mask_for(self, subject):
        if subject is not None and subject in self.masks:
            return self.masks[subject]
        if self.mask is not None:
            return self.mask
        return np.mean(np.stack(list(self.masks.values())), axis=0)

    @property
    def uses_filter(self) -> bool:
        return bool(getattr(self.model, "activation_filter", False))

    def export_modules(self):
        """(timing module or None, main module) with the exporter's exact outputs (see models)."""
        return (TimingExport(self.timing).eval() if self.timing is not None else None,
                GaitModelExport(self.model).eval())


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


def fingerprint(recordings) -> str:
    h = hashlib.sha256()
    for r in recordings:
        h.update(r.key.encode())
        h.update(np.ascontiguousarray(r.emg[:: max(1, r.emg.shape[0] // 4096)]).tobytes())
        h.update(np.ascontiguousarray(r.angle[:: max(1, r.angle.size // 4096)]).tobytes())
    return h.hexdigest()[:16]


def save_run(run: TrainedRun, out, data_fingerprint: str = "") -> None:
    import torch  # deferred: torch (train extra)


    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(to_toml(run.config))
    torch.save(run.model.state_dict(), out / "model.pt")
    if run.timing is not None:
        torch.save(run.timing.state_dict(), out / "timing.pt")
    (out / "filter.json").write_text(json.dumps(run.design.to_dict(), indent=1) + "\n")
    arrays = {f"subject:{s}": m for s, m in run.masks.items()}
    if run.mask is not None:
        arrays[RUN_MASK_KEY] = run.mask
    np.savez(out / "masks.npz", **arrays)
    L, S, H = run.spec.samples(run.fs)
    meta = {
        "schema": RUN_SCHEMA, "gaitcast_version": gaitcast.__version__,
        "channels": list(run.channels), "fs": run.fs,
        "window": {"window_s": run.spec.window_s, "stride_s": run.spec.stride_s, "horizon_s": run.spec.horizon_s,
                   "length": L, "stride": S, "horizon": H},
        "model": {"name": model_name(run.config), "variant": str(run.config["model"]["variant"]),
                  "decouple": bool(getattr(run.model, "decouple", False)),
                  "predict_activation": bool(getattr(run.model, "predict_activation", False)),
                  "activation_filter": run.uses_filter,
                  "switches": {k: bool(getattr(run.model, a, False)) for k, a in
                               (("D", "detach_amplitude"), ("U", "angle_units"), ("S", "select_angle"))},
                  "selection": ("validation angle RMSE" if (bool(getattr(run.model, "select_angle", False)) or
                                                            run.config["main"]["select"] == "angle")
                                else "validation loss"),
                  "outputs": list(getattr(run.model, "outputs", ("angle",))),
                  "target_mean": run.model.target_mean.tolist(), "target_std": run.model.target_std.tolist()},
        "target": run.target,
        "normalisation": {"subjects": {s: {"mean": m.tolist(), "std": sd.tolist()} for s, (m, sd) in run.stats.items()},
                          "run": {"mean": run.mean.tolist(), "std": run.std.tolist()}},
        "steps": run.steps, "warnings": list(run.warnings), "mask_source": run.mask_source,
        "data_fingerprint": data_fingerprint,
    }
    tmp = out / "run.json.tmp"
    tmp.write_text(json.dumps(meta, indent=1) + "\n")
    os.replace(tmp, out / "run.json")


def load_run(path) -> TrainedRun:
    """Everything a later step needs from a finished run folder (models in eval mode)."""
    import torch  # deferred: torch (train extra)


    p = Path(path)
    need = ["run.json", "config.toml", "model.pt", "filter.json", "masks.npz"]
    missing = [n for n in need if not (p / n).is_file()]
    if missing:
        raise BundleError(f"{p} is not a finished run folder: missing {', '.join(missing)}; run "
                          "`gaitcast train` to the end (or with --resume)")
    meta = json.loads((p / "run.json").read_text())
    if meta.get("schema") != RUN_SCHEMA:
        raise BundleError(f"{p}/run.json has schema {meta.get('schema')}, this gaitcast reads {RUN_SCHEMA}")
    cfg = load_config(p / "config.toml")
    w = meta["window"]
    spec = WindowSpec(w["window_s"], w["stride_s"], w["horizon_s"])
    channels, fs = tuple(meta["channels"]), float(meta["fs"])
    L = int(w["length"])
    model = build_model(meta["model"]["name"], len(channels), L, meta["model"]["variant"])
    model.load_state_dict(torch.load(p / "model.pt", weights_only=True))
    model.eval()
    timing = None
    if (p / "timing.pt").is_file():
        timing = TimingPredictor(len(channels), L)
        timing.load_state_dict(torch.load(p / "timing.pt", weights_only=True))
        timing.eval()
    elif meta["model"]["activation_filter"]:
        raise BundleError(f"{p}: the variant uses the activation filter but timing.pt is missing")
    with np.load(p / "masks.npz") as z:
        masks = {k.split(":", 1)[1]: z[k] for k in z.files if k.startswith("subject:")}
        run_mask = z[RUN_MASK_KEY] if RUN_MASK_KEY in z.files else None
    stats = {s: (np.asarray(v["mean"]), np.asarray(v["std"])) for s, v in meta["normalisation"]["subjects"].items()}
    design = ChainDesign.from_dict(json.loads((p / "filter.json").read_text()))
    return TrainedRun(cfg, channels, fs, spec, design, stats, masks, model, timing, meta.get("target"),
                      run_mask, meta.get("steps", {}), p, list(meta.get("warnings", [])), meta.get("mask_source"))


def predict(run: TrainedRun, recording, starts=None, subject=None, batch: int = 256) -> dict:
    """Per-window predictions for a recording. `starts`: window start samples (default: every stride,
    windows fully inside the recording). Stats and mask: the recording's subject's from the run (or
    `subject`'s), else the run's own. Returns arrays (N,): starts, label_index, angle, and for
    decoupled models pattern, mu, sigma; phase_start, phase_end when the timing predictor is used."""
    import torch  # deferred: torch (train extra)


    if tuple(recording.channels) != tuple(run.channels):
        raise DataError(f"recording {recording.key} has channels {list(recording.channels)}; the model was "
                        f"trained on {list(run.channels)} (same names, same order)")
    if recording.emg_fs != run.fs:
        raise DataError(f"recording {recording.key} is at {recording.emg_fs:g} Hz, the model at {run.fs:g} Hz")
    L, S, H = run.spec.samples(run.fs)
    n = recording.emg.shape[0]
    starts = window_starts(n, run.fs, run.spec) if starts is None else np.asarray(starts, np.int64)
    if starts.size and (starts.min() < 0 or starts.max() + L > n):
        raise DataError(f"window starts must lie in [0, {n - L}] for {recording.key}")
    who = subject or recording.subject
    mean, std = run.stats_for(who)
    z = dsp.preprocess(recording.emg, run.design, mean, std)
    view = window_view(z, L)
    mask = torch.from_numpy(np.asarray(run.mask_for(who), np.float32))[None]
    res = {k: [] for k in ("angle", "pattern", "mu", "sigma", "phase_start", "phase_end")}
    model, timing = run.model, run.timing
    model.eval()
    with torch.no_grad():
        for i in range(0, starts.size, batch):
            x = torch.from_numpy(np.ascontiguousarray(view[starts[i:i + batch]], dtype=np.float32))
            if run.uses_filter and timing is not None:
                ph = timing.phases(x).double()
                sl = mask_slices(mask, np.zeros(x.shape[0], np.int64), ph[:, 0], ph[:, 1], L)
                x = activation_filter(x, sl)
                res["phase_start"].append(ph[:, 0].numpy())
                res["phase_end"].append(ph[:, 1].numpy())
            out = model.denormalise(model(x))
            for k, v in out.items():
                res[k].append(v.double().numpy())
    pred = {k: np.concatenate(v) for k, v in res.items() if v}
    pred["starts"] = starts
    pred["label_index"] = starts + L - 1 + H
    return pred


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


def held_out_accuracy(run: TrainedRun, recordings, train_recordings) -> dict:
    """RMSE, NRMSE and R² (eqs. 10-12) of a trained run on held-out recordings, and of the mean
    predictor (the training recordings' mean angle: the floor a model must beat) on the same windows."""
    p_all, t_all = [], []
    for rec in recordings:
        pr = predict(run, rec)
        truth = angle_on_emg_timeline(rec)
        ok = pr["label_index"] < truth.size
        p_all.append(pr["angle"][ok])
        t_all.append(truth[pr["label_index"][ok]])
    pred = np.concatenate(p_all) if p_all else np.zeros(0)
    true = np.concatenate(t_all) if t_all else np.zeros(0)
    train_mean = float(np.nanmean(np.concatenate([angle_on_emg_timeline(r) for r in train_recordings])))
    return {"model": accuracy(pred, true), "mean_predictor": accuracy(np.full_like(true, train_mean), true),
            "n_windows": int(true.size)}
