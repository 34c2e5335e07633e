"""Online calibration (the paper's online test): a new bundle for the person wearing the device.

    1. rest_s (20 s) of sEMG from the source -> the normalisation statistics (mean/std per channel
       of the filtered, rectified signal: the same C++ chain the runtime runs)
    2. walk_s (10 s) of walking with knee-angle labels -> Step 3 fine-tuning of the bundle's trained
       run (needs torch and the run folder named in the bundle's provenance, or --run)
    3. a new bundle: the fine-tuned models (or, with finetune=False, the same models) with the new
       statistics, its activation mask from the walk, and provenance naming the original bundle,
       the source and what was done.

Labels come from the replay source itself (the recording's angle), from an LSL stream (aligned on
LSL timestamps), or from a recording file (aligned from the walk's first sample).
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from gaitcast.errors import ConfigError, DataError
from gaitcast.online.sources.base import check_against_bundle
from gaitcast import dsp
from gaitcast.data.recording import Recording
from gaitcast.dsp import ChainDesign

CALIB_SUBJECT = "CALIB"


def acquire(source, seconds: float, progress=None, what: str = "") -> tuple[np.ndarray, int, list]:
    """Read `seconds` of samples; returns (raw (n, C), index of its first sample, LSL timestamps
    of its blocks where the source has them)."""
    need = int(round(seconds * source.fs))
    parts, first, stamps, got, last_note = [], None, [], 0, -1
    while got < need:
        b = source.read(timeout_s=2.0)
        if b is None:
            if source.finished:
                raise DataError(f"calibration: the source {source.name} ended after {got / source.fs:.1f} s "
                                f"of the {seconds:g} s {what} recording; use a longer recording")
            raise DataError(f"calibration: no data from {source.name} for 2 s during the {what} recording; "
                            "check the stream")
        if not np.isfinite(b.samples).all():
            raise DataError(f"calibration: the {what} recording from {source.name} holds NaN/inf samples "
                            f"(near stream sample {b.start_index}); fix the electrodes and start again")
        first = b.start_index if first is None else first
        parts.append(b.samples)
        if getattr(b, "timestamps", None) is not None:
            stamps.append(b.timestamps)
        got += b.samples.shape[0]
        if progress and int(got / source.fs) != last_note:
            last_note = int(got / source.fs)
            progress(f"  {what}: {min(got, need) / source.fs:5.1f} / {seconds:g} s")
    return np.concatenate(parts)[:need], int(first), stamps


def labels_from_source(source, first: int, n: int):
    """The replay source's own knee angle for stream samples [first, first + n)."""
    truth = source.true_angle()
    if truth is None:
        raise ConfigError(f"calibration: {source.name} carries no knee angle; give the labels with "
                          "--labels lsl:NAME (a second stream) or --labels FILE")
    angle, afs = truth
    a0 = int(round(first / source.fs * afs))
    a1 = a0 + int(round(n / source.fs * afs))
    if a1 > len(angle):
        raise DataError("calibration: the recording's knee angle ends before its sEMG")
    return np.asarray(angle[a0:a1], np.float64), float(afs)


def _stats(raw: np.ndarray, design) -> tuple[np.ndarray, np.ndarray]:

    return dsp.calibrate(raw, design, settle_s=0.5)


def _sha_of_models(bundle: Path, man: dict) -> dict:
    return {k: v["sha256"] for k, v in man["models"].items() if v}


def _write_stats_only(bundle: Path, out: Path, man: dict, mean, std, prov: dict) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        for f in bundle.iterdir():
            if f.is_file() and f.name != "manifest.json":
                shutil.copy2(f, tmp / f.name)
        m = json.loads(json.dumps(man))
        m["calibration"] = {"mean": [float(v) for v in mean], "std": [float(v) for v in std]}
        m["provenance"] = {**m.get("provenance", {}), "calibration": prov}
        (tmp / "manifest.json").write_text(json.dumps(m, indent=1) + "\n")
        if out.exists():
            shutil.rmtree(out)
        tmp.replace(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _finetune(run_path, walk_rec, mean, std, out_run: Path, epochs: int | None, log):
    """Step 3 of the bundle's run on the calibration walk; returns the saved run folder."""
    from gaitcast.training import pipeline as pl  # deferred: torch (train extra)
    from gaitcast.training.run_folder import load_run, save_run  # deferred: torch (train extra)
    from gaitcast.training.steps import train_main  # deferred: torch (train extra)
    import torch  # deferred: torch (train extra)


    run = load_run(run_path)
    if tuple(run.channels) != tuple(walk_rec.channels) or run.fs != walk_rec.emg_fs:
        raise DataError(f"calibration: the run {run_path} was trained on {list(run.channels)} at {run.fs:g} Hz, "
                        f"the stream is {list(walk_rec.channels)} at {walk_rec.emg_fs:g} Hz")
    cfg = json.loads(json.dumps(run.config))
    if epochs is not None:
        cfg["finetune"]["epochs"] = int(epochs)
    item = pl.prepare(walk_rec, run.design)
    if item.labels is None or len(getattr(item.labels, "cycles", [])) < 3:
        raise DataError("calibration: fewer than 3 gait cycles were found in the walk's knee angle; walk "
                        "steadily for the whole recording (or lengthen it with --walk-s)")
    pl.normalise(item, walk_rec, mean, std, run.design)
    d = cfg["data"]
    masks = pl.subject_masks([item], run.fs, d["threshold"].lower(), int(d["mask_bins"]))
    subjects = [CALIB_SUBJECT]
    masks_t = torch.from_numpy(masks[CALIB_SUBJECT][None].astype(np.float32))
    tr = pl.build_windowset([item], run.spec, run.fs, subjects, "train", float(d["val_fraction"]), 0)
    va = pl.build_windowset([item], run.spec, run.fs, subjects, "val", float(d["val_fraction"]), 0)
    if len(tr) < 2:
        tr, va = pl.build_windowset([item], run.spec, run.fs, subjects, "all", 0.0, 0), va
    if len(tr) < 2:
        raise DataError(f"calibration: the walk gives {len(tr)} labelled window(s); record a longer walk")
    scaler = (run.model.target_mean.detach().numpy().astype(np.float64),
              run.model.target_std.detach().numpy().astype(np.float64))
    log(f"  step 3: fine-tuning on {len(tr)} windows of the calibration walk ({cfg['finetune']['epochs']} epochs)")
    run.model.train()
    res = train_main(run.model, tr, va, masks_t, scaler, cfg, run.timing, None, False, False, "finetune", log)
    run.model.eval()
    run.config = cfg
    run.stats = {**run.stats, CALIB_SUBJECT: (np.asarray(mean), np.asarray(std))}
    run.masks = {**run.masks, CALIB_SUBJECT: masks[CALIB_SUBJECT]}
    run.target, run.mask = CALIB_SUBJECT, masks[CALIB_SUBJECT]
    run.steps = {**run.steps, "online_calibration": {"best_val": res.best_val, "epochs_run": res.epochs_run,
                                                     "windows": len(tr)}}
    save_run(run, out_run, data_fingerprint=hashlib.sha256(walk_rec.emg.tobytes()).hexdigest()[:16])
    return out_run, run.steps["online_calibration"]


def calibrate_bundle(bundle, source, out, rest_s: float = 20.0, walk_s: float = 10.0, labels=None,
                     run=None, finetune: bool = True, epochs: int | None = None, progress=print,
                     source_spec: str = "") -> dict:
    """Run the calibration on `source` and write the new bundle `out`. Returns its provenance."""
    from gaitcast.training.export import export_run  # deferred: torch (train extra)
    bundle, out = Path(bundle), Path(out)
    if out.resolve() == bundle.resolve():
        raise ConfigError("calibration: --out must differ from --bundle (the original stays as it was)")
    man = json.loads((bundle / "manifest.json").read_text())
    fs, channels = float(man["fs_hz"]), list(man["channels"])
    check_against_bundle(source, channels, fs)
    design = ChainDesign.from_dict(man["filter"])
    progress(f"calibration 1/3: {rest_s:g} s recording for the normalisation statistics")
    rest, _, _ = acquire(source, rest_s, progress, "rest")
    mean, std = _stats(rest, design)
    progress(f"calibration 2/3: {walk_s:g} s walk with knee-angle labels")
    walk, first, stamps = acquire(source, walk_s, progress, "walk")
    if labels is None:
        angle, afs = labels_from_source(source, first, walk.shape[0])
    else:
        angle, afs = labels(first, walk.shape[0], stamps)
        afs = fs if afs is None else afs     # None: one label per EMG sample
    prov = {
        "time_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "from_bundle": str(bundle.resolve()), "from_models_sha256": _sha_of_models(bundle, man),
        "source": source_spec or source.name, "rest_s": rest_s, "walk_s": walk_s,
        "rest_samples": int(rest.shape[0]), "walk_samples": int(walk.shape[0]),
        "mean": [float(v) for v in mean], "std": [float(v) for v in std],
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    run_path = run or man.get("provenance", {}).get("run")
    if finetune:
        if not run_path or not (Path(run_path) / "run.json").is_file():
            raise ConfigError(f"calibration: fine-tuning needs the bundle's trained run folder "
                              f"({run_path or 'not named in the bundle'}); pass --run RUN, or --no-finetune "
                              "for new normalisation statistics only")
        try:
            import torch  # noqa: F401  # deferred: torch (train extra)
        except ImportError as exc:
            raise ConfigError(f"calibration: fine-tuning needs torch ({exc}); install gaitcast[train] or "
                              "pass --no-finetune") from exc

        walk_rec = Recording(walk, fs, angle, afs, channels, CALIB_SUBJECT, "walk")
        progress("calibration 3/3: fine-tune (Step 3) and export the new bundle")
        work = Path(tempfile.mkdtemp(prefix=".calibration-run-", dir=out.parent))
        run_out, ft = _finetune(run_path, walk_rec, mean, std, work / "run", epochs, progress)
        prov["finetune"] = {"run": str(Path(run_path).resolve()), **ft}
        keep_run = out.parent / f"{out.name}.run"
        if keep_run.exists():
            shutil.rmtree(keep_run)
        shutil.move(str(run_out), keep_run)
        shutil.rmtree(work, ignore_errors=True)
        prov["finetuned_run"] = str(keep_run.resolve())
        saf = man.get("safety", {})
        export_run(keep_run, out, overwrite=True, data_raw=walk,
                   safety={k: saf[k] for k in ("min_angle_deg", "max_angle_deg", "max_rate_deg_s") if k in saf})
        m = json.loads((out / "manifest.json").read_text())
        m["provenance"] = {**m.get("provenance", {}), "calibration": prov}
        (out / "manifest.json").write_text(json.dumps(m, indent=1) + "\n")
    else:
        progress("calibration 3/3: new bundle with the new statistics (models unchanged)")
        prov["finetune"] = None
        _write_stats_only(bundle, out, man, mean, std, prov)
    return prov
