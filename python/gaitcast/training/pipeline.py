"""From recordings to training batches: preprocessing, labels, per-subject statistics and masks,
windows (views) and a batch iterator.

Leakage rules: the z-score statistics and principal activation masks of a subject come only from
the recordings handed in for learning (training recordings, or the target's calibration part); test
recordings are preprocessed with those stored values. Preprocessing is the C++ chain of gaitcast.dsp
(the runtime's own code); normalisation is per subject (each user calibrates the runtime with their
own 20 s recording, paper Section III-D).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitcast.errors import DataError
from gaitcast import dsp
from gaitcast.data.labels import GaitLabels, angle_on_emg_timeline, gait_labels
from gaitcast.data.masks import cycle_bins, detect_activation
from gaitcast.data.recording import Recording
from gaitcast.data.windows import make_windows, window_view
from gaitcast.training.config import window_spec
import warnings

SETTLE_S = 0.5  # filter start-up transient left out of the statistics (as gaitcast.dsp.calibrate)


def chain_design(cfg: dict, fs: float):
    d = cfg["data"]
    notch = float(d["notch_hz"]) or None

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the upper-edge clamp is recorded in design.notes
        return dsp.design_chain(fs, band=tuple(d["band_hz"]), order=int(d["order"]), notch_hz=notch)


def check_compatible(recordings) -> tuple[tuple[str, ...], float]:
    """All recordings must share channels (names and order) and EMG rate."""
    recordings = list(recordings)
    if not recordings:
        raise DataError("no recordings to train on; check --data and the subject selection")
    ch, fs = recordings[0].channels, recordings[0].emg_fs
    for r in recordings[1:]:
        if r.channels != ch:
            raise DataError(f"recording {r.key} has channels {list(r.channels)} but {recordings[0].key} has "
                            f"{list(ch)}; one model needs the same channels in the same order")
        if r.emg_fs != fs:
            raise DataError(f"recording {r.key} is at {r.emg_fs:g} Hz but {recordings[0].key} at {fs:g} Hz; "
                            "resample to one rate first")
    return ch, fs


def head(rec, fraction: float):
    """The first `fraction` of a recording as its own Recording (a target's calibration part)."""
    n = int(round(rec.emg.shape[0] * fraction))
    m = int(round(rec.angle.size * fraction))
    return Recording(rec.emg[:n], rec.emg_fs, rec.angle[:m], rec.angle_fs, rec.channels, rec.subject,
                     f"{rec.trial}[:{fraction:g}]", rec.speed_kmh, dict(rec.meta, calibration_part=fraction))


@dataclass
class Prepared:
    """One preprocessed, labelled recording."""

    key: str
    subject: str
    rectified: np.ndarray          # (n, C) filtered + rectified, not z-scored
    labels: object                 # GaitLabels
    z: np.ndarray | None = None    # (n, C) z-scored (filled by `normalise`)
    windows: object | None = None  # gaitcast.data.windows.Windows


def prepare(rec, design, require_cycles: bool = True, angle_only_ok: bool = False) -> Prepared:
    """`angle_only_ok`: a recording without a complete gait cycle (a short calibration part) gets
    angle-only labels instead of an error: the angle where it is known, G/mu/sigma/phase NaN."""
    lab = prepare_labels(rec, angle_only_ok) if require_cycles else None
    return Prepared(rec.key, rec.subject, dsp.preprocess(rec.emg, design), lab)


def prepare_labels(rec, angle_only_ok: bool = False):
    """The labels `prepare` gives a recording, without its EMG preprocessing."""
    try:
        return gait_labels(rec)
    except DataError:
        if not angle_only_ok:
            raise
        return angle_only_labels(rec)


def angle_only_labels(rec):
    """GaitLabels of a recording holding no complete gait cycle: the angle on the EMG timeline, valid
    where it is finite; pattern, mu, sigma and phase are undefined (NaN) and there are no cycles."""
    angle = angle_on_emg_timeline(rec)
    nan = np.full(angle.size, np.nan)
    return GaitLabels(angle, nan, nan.copy(), nan.copy(), nan.copy(), np.isfinite(angle), np.zeros(0, np.int64))


def has_cycles(it: Prepared) -> bool:
    return it.labels is not None and it.labels.n_cycles > 0


def subject_stats(items: list[Prepared], fs: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-subject (mean, std) of the rectified EMG, pooled over that subject's recordings."""
    acc: dict[str, list] = {}
    skip = int(SETTLE_S * fs)
    for it in items:
        y = it.rectified[skip:] if it.rectified.shape[0] > 4 * skip else it.rectified
        y = y.astype(np.float64)
        a = acc.setdefault(it.subject, [0, 0.0, 0.0])
        a[0] += y.shape[0]
        a[1] = a[1] + y.sum(axis=0)
        a[2] = a[2] + np.square(y).sum(axis=0)
    out = {}
    for s, (n, s1, s2) in acc.items():
        mean = s1 / n
        std = np.sqrt(np.maximum(s2 / n - mean ** 2, 0.0))
        bad = np.flatnonzero(~(std > 0))
        if bad.size:
            raise DataError(f"subject {s}: channel(s) {bad.tolist()} are flat (std 0); check the electrodes")
        out[s] = (mean, std)
    return out


def pooled_stats(stats: dict) -> tuple[np.ndarray, np.ndarray]:
    """Average of per-subject statistics (used for a subject that brought no calibration data)."""
    means = np.stack([m for m, _ in stats.values()])
    stds = np.stack([s for _, s in stats.values()])
    return means.mean(axis=0), stds.mean(axis=0)


def subject_masks(items: list[Prepared], fs: float, threshold: str, bins: int) -> dict[str, np.ndarray]:
    """Per-subject principal activation masks (bins, C) from the given (learning) recordings."""
    parts: dict[str, list] = {}
    for it in items:
        if not has_cycles(it):  # no complete cycle: nothing to bin (the subject may get no mask)
            continue
        act = detect_activation(it.rectified, fs, threshold)
        parts.setdefault(it.subject, []).append(cycle_bins(act, it.labels.cycles, bins))
    out = {}
    for s, p in parts.items():
        m = np.nanmean(np.concatenate(p), axis=0)
        out[s] = np.nan_to_num(m, nan=float(np.nanmean(m)) if np.isfinite(m).any() else 0.0)
    return out


def normalise(it: Prepared, rec, mean, std, design) -> None:
    """z-scored EMG from the C++ chain run with the statistics (the runtime's exact code path)."""
    it.z = dsp.preprocess(rec.emg, design, mean, std)


def split_starts(starts: np.ndarray, n: int, L: int, H: int, val_fraction: float):
    """Split a recording's window starts in time: train windows end (label included) before the cut,
    validation windows start one full window after it, so no sample is in both."""
    if val_fraction <= 0:
        return starts, starts[:0]
    cut = int(n * (1.0 - val_fraction))
    train = starts[starts + L - 1 + H < cut]
    val = starts[starts >= cut + L]
    return train, val


def thin(idx: np.ndarray, cap: int) -> np.ndarray:
    if cap and idx.size > cap:
        return idx[np.linspace(0, idx.size - 1, cap).round().astype(np.int64)]
    return idx


@dataclass
class WindowSet:
    """Windows of several recordings addressed by one flat index; windows stay views until batched.

    Arrays are (N,): rec (which recording), start (sample), subject (index into `subjects`),
    pattern, mu, sigma, angle (at the label sample), phase_start, phase_end (true phases).
    """
    views: list                    # per recording: (n - L + 1, C, L) read-only window view
    rec: np.ndarray
    start: np.ndarray
    subject: np.ndarray
    pattern: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    angle: np.ndarray
    phase_start: np.ndarray
    phase_end: np.ndarray
    channels: int
    length: int
    keys: list = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.start.size)

    def subset(self, idx) -> "WindowSet":
        idx = np.asarray(idx, np.int64)
        return WindowSet(self.views, self.rec[idx], self.start[idx], self.subject[idx], self.pattern[idx],
                         self.mu[idx], self.sigma[idx], self.angle[idx], self.phase_start[idx],
                         self.phase_end[idx], self.channels, self.length, self.keys)

    @property
    def cycle_labelled(self) -> np.ndarray:
        """(N,) bool: windows whose G, mu, sigma and phases are defined (inside complete cycles)."""
        return np.isfinite(self.pattern) & np.isfinite(self.phase_start) & np.isfinite(self.phase_end)

    def targets(self, decouple: bool) -> np.ndarray:
        return (np.stack([self.pattern, self.mu, self.sigma], 1) if decouple
                else self.angle[:, None]).astype(np.float32)

    def gather(self, idx, out: np.ndarray | None = None) -> np.ndarray:
        """(B, C, L) float32 copy of the windows at flat indices `idx` (grouped per recording)."""
        idx = np.asarray(idx)
        out = np.empty((idx.size, self.channels, self.length), np.float32) if out is None else out
        recs = self.rec[idx]
        for r in np.unique(recs):
            pos = np.flatnonzero(recs == r)
            out[pos] = self.views[r][self.start[idx[pos]]]
        return out


def build_windowset(items: list[Prepared], spec, fs: float, subjects: list[str], which: str = "all",
                    val_fraction: float = 0.0, cap: int = 0) -> WindowSet:
    """Windows of prepared, normalised recordings. `which`: 'all', 'train' or 'val' part in time."""
    L, _, H = spec.samples(fs)
    cols = {k: [] for k in ("rec", "start", "subject", "pattern", "mu", "sigma", "angle", "ps", "pe")}
    views, keys = [], []
    for r, it in enumerate(items):
        n = it.z.shape[0]
        if n < L:  # shorter than one window: contributes none
            views.append(None)
            keys.append(it.key)
            continue
        w = make_windows(it.z, it.labels, fs, spec)
        keep = np.arange(len(w))
        if which != "all":
            tr, va = split_starts(w.starts, n, L, H, val_fraction)
            chosen = tr if which == "train" else va
            keep = np.flatnonzero(np.isin(w.starts, chosen))
        keep = thin(keep, cap)
        views.append(w.x)
        keys.append(it.key)
        cols["rec"].append(np.full(keep.size, r, np.int64))
        cols["start"].append(w.starts[keep])
        cols["subject"].append(np.full(keep.size, subjects.index(it.subject), np.int64))
        for k, src in (("pattern", w.pattern), ("mu", w.mu), ("sigma", w.sigma), ("angle", w.angle),
                       ("ps", w.phase_start), ("pe", w.phase_end)):
            cols[k].append(src[keep])
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in cols.items()}
    C = items[0].z.shape[1] if items else 0
    return WindowSet(views, cat["rec"].astype(np.int64), cat["start"].astype(np.int64),
                     cat["subject"].astype(np.int64), cat["pattern"], cat["mu"], cat["sigma"], cat["angle"],
                     cat["ps"], cat["pe"], C, L, keys)


def dataset_windowset(ds, cfg: dict, which: str = "all", val_fraction: float = 0.0, cap: int = 0,
                      threshold: str = "mean", bins: int = 100):
    """Every recording of `ds` prepared and normalised with its own subject's statistics, as one
    WindowSet, plus the (subjects, bins, C) mask tensor in `ds.subjects()` order. For benchmarks and
    tests that need real windows without the train/calibration split of `run.train_pipeline`."""
    import torch  # deferred: torch (train extra)


    fs = ds[0].emg_fs
    design = chain_design(cfg, fs)
    items = [prepare(r, design) for r in ds]
    stats = subject_stats(items, fs)
    masks = subject_masks(items, fs, threshold, bins)
    for it, r in zip(items, ds):
        normalise(it, r, *stats[r.subject], design)
    subjects = ds.subjects()
    ws = build_windowset(items, window_spec(cfg), fs, subjects, which, val_fraction, cap)
    return ws, torch.from_numpy(np.stack([masks[s] for s in subjects]).astype(np.float32))


def unlabelled_batches(items: list[Prepared], spec, fs: float, batch: int):
    """A callable giving, on each call, every stride window of the normalised `items` as (B, C, L)
    float32 tensors: the label sample need not exist (AdaBN's statistics need no labels)."""
    import torch  # deferred: torch (train extra)


    L, S, _ = spec.samples(fs)

    def gen():
        for it in items:
            if it.z.shape[0] < L:
                continue
            view = window_view(it.z, L)
            starts = np.arange(0, it.z.shape[0] - L + 1, S)
            for i in range(0, starts.size, batch):
                yield torch.from_numpy(np.ascontiguousarray(view[starts[i:i + batch]], dtype=np.float32))
    return gen


def windowset_batches(ws: WindowSet, batch: int):
    """A callable giving every window of `ws` as (B, C, L) float32 tensors, in order."""
    import torch  # deferred: torch (train extra)

    def gen():
        for i in range(0, len(ws), batch):
            yield torch.from_numpy(ws.gather(np.arange(i, min(i + batch, len(ws)))))
    return gen
