"""A run folder on disk: `TrainedRun` (what training produced), `save_run` and `load_run`
(run.json, config.toml, weights) and the data fingerprint that ties a run to its recordings."""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaitcast.errors import BundleError
from gaitcast.data.windows import WindowSpec
from gaitcast.dsp import ChainDesign
from gaitcast.training.config import load_config, model_name, to_toml
from gaitcast.training.models import build_model
from gaitcast.training.models.proposed import GaitModelExport
from gaitcast.training.models.timing import TimingExport, TimingPredictor
from gaitcast.training.pipeline import pooled_stats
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
