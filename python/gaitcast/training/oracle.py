"""Table VIII: the activation mask's "performance upper limits" (paper Section II-E).

The mask comes from the double-threshold detector (DT, gaitcast.data.masks) or from the
low-frequency MEMD component (MEMD, gaitcast.data.memd), and is cut at the *true* phases of each
window (from the gait-cycle labels of the recording itself, test recordings included: that is what
makes it an upper limit, no timing predictor is involved). It enters the network either
- as extra input channels (I): the window (C, L) and its mask slice (C, L) stacked to (2C, L), or
- as weights on the input (W): the paper's activation filter x * m / RMS(m) (the runtime's C++ code).

The network is the proposed model with decoupling (switch A: pattern and amplitude heads), without
the activation decoder (B) and the timing-predictor filter (C), so the four variants differ only in
how the true-timing mask is used; `gaitcast evaluate` compares them with the proposed model (ABC).
Steps 2 and 3 are the usual (`steps.main_loss`, same optimiser, epochs, fine-tuning); step 1 is not
needed. Windows whose start or end lies outside an accepted gait cycle get the phase of the nearest
cycle, extrapolated with that cycle's length (`true_phases`).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch

from gaitcast import dsp
from gaitcast.data.labels import gait_labels
from gaitcast.data.memd import mask_from_cycle_bins, memd_cycle_bins
from gaitcast.data.windows import window_view
from gaitcast.errors import ConfigError, DataError
from gaitcast.training import pipeline as pl
from gaitcast.training.evaluation_models import training_config
from gaitcast.training.loop import fit as fit_step
from gaitcast.training.masking import activation_filter, mask_slices
from gaitcast.training.models.proposed import GaitModel
from gaitcast.training.config import window_spec
from gaitcast.training.run import _res
from gaitcast.training.steps import Batcher, epoch_batches, main_loss, mean_loss, step_spec

VARIANTS = ("DT_I", "DT_W", "MEMD_I", "MEMD_W")


def parse_variant(v) -> tuple[str, str]:
    s = str(v).strip().upper()
    if s not in VARIANTS:
        raise ConfigError(f"oracle variant {v!r}: use one of {', '.join(VARIANTS)} (mask source DT or MEMD, "
                          "used as extra input channels I or as weights on the input W)")
    src, mode = s.split("_")
    return src, mode


def true_phases(labels, idx) -> np.ndarray:
    """Gait phase at sample indices `idx` from the labels; outside accepted cycles, the phase of the
    nearest cycle extrapolated with its length."""
    idx = np.asarray(idx, np.int64)
    ph = labels.phase[np.clip(idx, 0, labels.phase.size - 1)].astype(np.float64)
    bad = ~np.isfinite(ph)
    if bad.any():
        cyc = np.asarray(labels.cycles, np.int64).reshape(-1, 2)
        if cyc.shape[0] == 0:
            raise DataError("true-timing masks need gait cycles in the recording (none were found)")
        mid = cyc.mean(axis=1)
        j = np.abs(idx[bad, None] - mid[None, :]).argmin(axis=1)
        s, e = cyc[j, 0], cyc[j, 1]
        ph[bad] = ((idx[bad] - s) / (e - s)) % 1.0
    return ph


MEMD_SECONDS = 20.0  # of each recording decomposed for its MEMD mask (about 15-20 gait cycles)


def subject_memd_masks(items, fs: float, bins: int, cache: Path | None = None,
                       seconds: float = MEMD_SECONDS) -> dict:
    """Per-subject MEMD masks from prepared recordings (cycles pooled): the first `seconds` of each
    recording are decomposed (the cycles inside them binned), which bounds MEMD's cost on long
    recordings; a subject's mask still pools every recording. The decomposition of one recording
    depends on that recording alone, so it may be cached by content (`cache`)."""


    parts: dict = {}
    for it in items:
        if it.labels is None or it.labels.n_cycles == 0:
            continue
        n = min(it.rectified.shape[0], int(round(seconds * fs))) if seconds else it.rectified.shape[0]
        cyc = it.labels.cycles[it.labels.cycles[:, 1] <= n]
        if cyc.shape[0] == 0:           # no complete cycle in the first seconds: take the whole recording
            n, cyc = it.rectified.shape[0], it.labels.cycles
        rect = it.rectified[:n]
        per = None
        if cache is not None:
            h = hashlib.sha256(np.ascontiguousarray(rect).tobytes())
            h.update(np.ascontiguousarray(cyc).tobytes())
            h.update(f"{fs}|{bins}".encode())
            f = cache / f"{h.hexdigest()[:20]}.npy"
            if f.is_file():
                per = np.load(f)
        if per is None:
            per = memd_cycle_bins(rect, fs, cyc, bins)
            if cache is not None:
                cache.mkdir(parents=True, exist_ok=True)
                tmp = f.with_suffix(".tmp.npy")
                np.save(tmp, per)
                tmp.replace(f)
        parts.setdefault(it.subject, []).append(per)
    return {s: mask_from_cycle_bins(p) for s, p in parts.items()}


class OracleBatcher:
    """Batches of an oracle variant: the window with its true-phase mask slice stacked (I) or
    applied as the activation filter (W); targets as the proposed model's (G, mu, sigma)."""

    def __init__(self, ws, phases, masks_t, mode: str, scaler):

        self.base = Batcher(ws, None, True, scaler)
        self.ws, self.phases, self.masks_t, self.mode = ws, phases, masks_t, mode

    def __call__(self, idx, rng=None) -> dict:

        idx = np.asarray(idx)
        b = self.base(idx, rng)
        sl = mask_slices(self.masks_t, self.ws.subject[idx], self.phases[idx, 0], self.phases[idx, 1],
                         self.ws.length)
        b["x"] = combine(b["x"], sl, self.mode)
        return b


def combine(x, sl, mode: str):

    return torch.cat([x, sl], dim=1) if mode == "I" else activation_filter(x, sl)


def _phases_of(ws, items) -> np.ndarray:
    out = np.empty((len(ws), 2))
    for r in np.unique(ws.rec):
        pos = np.flatnonzero(ws.rec == r)
        lab = items[r].labels
        out[pos, 0] = true_phases(lab, ws.start[pos])
        out[pos, 1] = true_phases(lab, ws.start[pos] + ws.length - 1)
    return out


class OracleRun:
    def __init__(self, model, mode, design, mean, std, mask, spec, fs, steps):
        self.model, self.mode, self.design, self.mean, self.std = model, mode, design, mean, std
        self.mask, self.spec, self.fs, self.steps = mask, spec, fs, steps

    def predict(self, rec, starts) -> dict:

        L = self.spec.samples(self.fs)[0]
        starts = np.asarray(starts, np.int64)
        z = dsp.preprocess(rec.emg, self.design, self.mean, self.std)
        view = window_view(z, L)
        lab = gait_labels(rec)
        mask = torch.from_numpy(np.asarray(self.mask, np.float32))[None]
        res = {k: [] for k in ("angle", "pattern", "mu", "sigma")}
        self.model.eval()
        with torch.no_grad():
            for i in range(0, starts.size, 256):
                s = starts[i:i + 256]
                x = torch.from_numpy(np.ascontiguousarray(view[s], dtype=np.float32))
                sl = mask_slices(mask, np.zeros(s.size, np.int64), true_phases(lab, s),
                                 true_phases(lab, s + L - 1), L)
                out = self.model.denormalise(self.model(combine(x, sl, self.mode)))
                for k, v in out.items():
                    res[k].append(v.double().numpy())
        return {k: np.concatenate(v) if v else np.zeros(0) for k, v in res.items()}

    def state(self) -> dict:
        params = [p.detach().double().numpy().ravel() for p in self.model.state_dict().values()]
        return {"mean": self.mean, "std": self.std, "mask": self.mask, "weights": np.concatenate(params)}


def train_oracle(train_recordings, calib_recordings, cfg: dict, variant: str, out: Path | None = None,
                 log=None, cache: Path | None = None) -> OracleRun:
    """Steps 2-3 of an oracle variant (see the module docstring) on the given recordings."""

    src, mode = parse_variant(variant)
    log = log or (lambda m: None)
    channels, fs = pl.check_compatible(list(train_recordings) + list(calib_recordings))
    spec = window_spec(cfg)
    L = spec.samples(fs)[0]
    d = cfg["data"]
    design = pl.chain_design(cfg, fs)
    tr = [pl.prepare(r, design) for r in train_recordings]
    ca = [pl.prepare(r, design, angle_only_ok=True) for r in calib_recordings]
    stats = pl.subject_stats(tr + ca, fs)
    bins = int(d["mask_bins"])
    log(f"oracle {variant}: {src} masks of {len({it.subject for it in tr + ca})} subject(s)")
    masks = (pl.subject_masks(tr + ca, fs, d["threshold"].lower(), bins) if src == "DT"
             else subject_memd_masks(tr + ca, fs, bins, cache))
    for it, r in zip(tr + ca, list(train_recordings) + list(calib_recordings)):
        pl.normalise(it, r, *stats[r.subject], design)
    subjects = list(dict.fromkeys(it.subject for it in tr + ca))
    train_subjects = list(dict.fromkeys(it.subject for it in tr))
    target = ca[0].subject if ca else None
    avg = np.mean(np.stack([masks[s] for s in train_subjects if s in masks]), axis=0)
    run_mask = masks.get(target, avg)
    masks_t = torch.from_numpy(np.stack([masks.get(s, avg) for s in subjects]).astype(np.float32))
    vf, cap = float(d["val_fraction"]), int(d["max_windows"])
    tr_ws = pl.build_windowset(tr, spec, fs, subjects, "train", vf, cap)
    va_ws = pl.build_windowset(tr, spec, fs, subjects, "val", vf, cap)
    torch.manual_seed(int(cfg["optim"]["seed"]))
    model = GaitModel(len(channels) * (2 if mode == "I" else 1), L, decouple=True, predict_activation=False,
                      activation_filter=False)
    t = tr_ws.targets(True).astype(np.float64)
    scaler = (t.mean(axis=0), np.maximum(t.std(axis=0), 1e-6))
    with torch.no_grad():
        model.target_mean.copy_(torch.from_numpy(scaler[0]))
        model.target_std.copy_(torch.from_numpy(scaler[1]))
    loss_fn = main_loss(float(cfg["main"]["alpha"]))
    bs = int(cfg["optim"]["batch_size"])
    steps = {}

    def run_step(name, tws, vws, items):
        tb = OracleBatcher(tws, _phases_of(tws, items), masks_t, mode, scaler)
        vb = OracleBatcher(vws, _phases_of(vws, items), masks_t, mode, scaler) if len(vws) else tb
        nv = len(vws) if len(vws) else min(len(tws), 1024)
        res = fit_step(model, step_spec(cfg, name), lambda rng: epoch_batches(len(tws), bs, rng), tb,
                  lambda m: mean_loss(m, loss_fn, vb, nv), loss_fn,
                  checkpoint=None if out is None else Path(out) / "checkpoints" / f"{name}.pt",
                  resume=out is not None, progress=False, log=log)
        steps[name] = _res(res, len(tws), bs)

    log(f"step 2: oracle {variant} on {len(tr_ws)} windows")
    run_step("main", tr_ws, va_ws, tr)
    cycles = sum(it.labels.n_cycles for it in ca if it.labels is not None)
    if ca and int(cfg["finetune"]["epochs"]) > 0:
        if cycles < max(1, int(cfg["finetune"]["min_cycles"])):
            steps["finetune"] = {"skipped": True, "cycles": cycles}
        else:
            c_tr = pl.build_windowset(ca, spec, fs, subjects, "train", vf, cap)
            c_va = pl.build_windowset(ca, spec, fs, subjects, "val", vf, cap)
            c_tr = c_tr.subset(np.flatnonzero(c_tr.cycle_labelled))
            c_va = c_va.subset(np.flatnonzero(c_va.cycle_labelled))
            if len(c_tr) >= 2:
                log(f"step 3: fine-tuning oracle {variant} on {len(c_tr)} calibration windows")
                run_step("finetune", c_tr, c_va, ca)
            else:
                steps["finetune"] = {"skipped": True, "windows": len(c_tr)}
    model.eval()
    mean, std = stats[target] if target in stats else pl.pooled_stats({s: stats[s] for s in train_subjects})
    return OracleRun(model, mode, design, mean, std, run_mask, spec, fs, steps)


def fit(task):
    """The grid's entry point for model `oracle` (gaitcast.evaluation.models): the unit's training
    config is the proposed model's, variant A, with the grid's overrides and axes (as
    evaluation_models builds it); MEMD decompositions are cached per recording content under
    EXP/cache/memd, so a grid decomposes each recording once (no leakage: a decomposition depends on
    that recording alone)."""

    u = dict(task.config)
    cfg = training_config({**u, "model": "proposed", "variant": "A"})
    work = task.work_dir
    cache = work.parents[2] / "cache" / "memd" if work is not None and len(work.parents) > 2 else None
    return train_oracle(task.train, task.calib, cfg, u["variant"], out=work, log=task.log, cache=cache)

