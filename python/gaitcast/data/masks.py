"""Muscle principal activation masks (paper Section II-B).

1. `detect_activation`: double-threshold detector on the band-passed, notched, rectified EMG (the
   gaitcast.dsp chain without z-score). Per channel eps = half of its mean (the paper's "Q2", its
   best), Q1 or Q3; the signal is cut into detection windows of l samples (5 ms); a window is active
   when more than r samples exceed eps; then states shorter than 30 ms are flipped (short gaps inside
   a burst first, then short bursts).
2. `principal_mask`: each gait cycle's binary activation resized to `bins` phase bins (fraction of
   the bin's samples active), averaged over cycles: a (bins, C) mask in [0, 1].
3. `mask_slice`: the part of the mask between a window's start and end phase, wrapping at the cycle
   boundary, linearly interpolated to the window length. The C++ runtime re-implements it exactly.
"""
from __future__ import annotations

import math

import numpy as np

from gaitcast.errors import ConfigError, DataError
from gaitcast import dsp
from gaitcast.data.labels import REL_CYCLE_BAND, gait_labels
import warnings

THRESHOLDS = ("q1", "mean", "q3")


def rectified(rec, design=None) -> np.ndarray:
    """Band-passed, notched, rectified EMG of a recording (float32 (n, C)), no z-score: the same C++
    chain as training and the runtime."""
    if design is None:

        # design_chain's clamp of 500 Hz to 0.45 fs is expected for 1000 Hz data: not worth a
        # warning per recording here (the design's `notes` still record it).
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="upper band edge", category=UserWarning)
            design = dsp.design_chain(rec.emg_fs)
    return dsp.preprocess(rec.emg, design)


def _flip_short_runs(state: np.ndarray, value: bool, min_len: int) -> None:
    """In place: runs equal to `value` shorter than `min_len` elements become `not value`."""
    if min_len <= 1 or state.size == 0:
        return
    d = np.diff(np.concatenate([[False], state == value, [False]]).astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    for s, e in zip(starts[(ends - starts) < min_len], ends[(ends - starts) < min_len]):
        state[s:e] = not value


def detect_activation(x, fs: float, threshold: str = "mean", detect_ms: float = 5.0, r: int = 1,
                      min_state_ms: float = 30.0) -> np.ndarray:
    """Binary activation (n, C) of filtered + rectified EMG `x` (n, C); see the module docstring."""
    x = np.asarray(x)
    if x.ndim != 2 or x.shape[0] == 0:
        raise DataError(f"activation detection needs an (n, C) array, got shape {x.shape}")
    t = str(threshold).lower()
    if t in ("q2",):
        t = "mean"
    if t not in THRESHOLDS:
        raise ConfigError(f"threshold must be one of {THRESHOLDS} (the paper's Q1, Q2 = mean, Q3), got {threshold!r}")
    n, C = x.shape
    l = max(1, round(detect_ms * fs / 1000.0))
    m = max(1, round(min_state_ms * fs / 1000.0))
    if t == "mean":
        eps = 0.5 * x.mean(axis=0, dtype=np.float64)
    else:
        eps = 0.5 * np.quantile(x, 0.25 if t == "q1" else 0.75, axis=0)
    nb = -(-n // l)
    above = np.zeros((nb * l, C), bool)
    above[:n] = x > eps
    counts = above.reshape(nb, l, C).sum(axis=1)
    win = counts > r
    # Run lengths in windows: a run of k windows spans k*l samples (flip when < m samples).
    min_windows = math.ceil(m / l)
    for c in range(C):
        col = win[:, c]
        _flip_short_runs(col, False, min_windows)  # short gaps inside bursts first
        _flip_short_runs(col, True, min_windows)   # then short bursts
    return np.repeat(win, l, axis=0)[:n]


def _cycle_pairs(boundaries, n: int, valid=None) -> np.ndarray:

    b = np.asarray(boundaries, dtype=np.int64).reshape(-1)
    if b.size < 2:
        return np.zeros((0, 2), np.int64)
    if np.any(np.diff(b) <= 0) or b[0] < 0 or b[-1] > n:
        raise DataError("gait-cycle boundaries must be increasing sample indices inside the recording")
    pairs = np.stack([b[:-1], b[1:]], axis=1)
    if valid is not None:
        v = np.asarray(valid, bool)
        keep = v[pairs[:, 0]] & v[pairs[:, 1] - 1]
    else:
        lens = pairs[:, 1] - pairs[:, 0]
        med = np.median(lens)
        keep = (lens >= REL_CYCLE_BAND[0] * med) & (lens <= REL_CYCLE_BAND[1] * med)
    return pairs[keep]


def cycle_bins(activation, cycles, bins: int = 100) -> np.ndarray:
    """Per-cycle resized activation: (K, bins, C) fraction of each phase bin's samples active."""
    a = np.asarray(activation)
    cycles = np.asarray(cycles, dtype=np.int64).reshape(-1, 2)
    K, C = cycles.shape[0], a.shape[1]
    if K == 0:
        return np.zeros((0, bins, C))
    lens = cycles[:, 1] - cycles[:, 0]
    idx = np.concatenate([np.arange(s, e) for s, e in cycles])
    cyc = np.repeat(np.arange(K), lens)
    local = idx - np.repeat(cycles[:, 0], lens)
    b = np.minimum((local * bins) // np.repeat(lens, lens), bins - 1)
    key = cyc * bins + b
    cnt = np.bincount(key, minlength=K * bins).astype(np.float64)
    out = np.empty((K * bins, C))
    for c in range(C):
        out[:, c] = np.bincount(key, weights=a[idx, c].astype(np.float64), minlength=K * bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        out /= cnt[:, None]
    return out.reshape(K, bins, C)


def principal_mask(activation, boundaries, bins: int = 100, valid=None) -> np.ndarray:
    """The principal activation mask (bins, C) in [0, 1] from a binary activation (n, C) and the
    gait-cycle boundaries. Pass `valid` (GaitLabels.valid) to use exactly the labelled cycles."""
    a = np.asarray(activation)
    if a.ndim != 2:
        raise DataError(f"activation must be (n, C), got shape {a.shape}")
    if bins < 2:
        raise ConfigError(f"bins must be >= 2, got {bins}")
    per = cycle_bins(a, _cycle_pairs(boundaries, a.shape[0], valid), bins)
    if per.shape[0] == 0:
        raise DataError("no complete gait cycle to build an activation mask from; "
                        "the recording needs at least two detected flexion peaks")
    # Cycles shorter than `bins` samples leave empty bins (NaN): average over the cycles that have them.
    return _finite_mask(per)


def _finite_mask(per: np.ndarray) -> np.ndarray:
    empty = np.isnan(per).all(axis=0).any(axis=1)
    if empty.any():
        raise DataError(f"phase bin(s) {np.flatnonzero(empty)[:5].tolist()} hold no sample of any cycle: the "
                        f"cycles are shorter than {per.shape[1]} samples; use fewer bins or the EMG timeline")
    return np.nanmean(per, axis=0)


def mask_slice(mask, phase_start: float, phase_end: float, length: int) -> np.ndarray:
    """(length, C) float32 slice of a (bins, C) mask between two phases (exact shared algorithm,
    see the module docstring and docs/data-format.md; bin k is centred on phase (k + 0.5) / bins)."""
    mask = np.asarray(mask, dtype=np.float64)
    if mask.ndim != 2:
        raise DataError(f"mask must be (bins, C), got shape {mask.shape}")
    if length < 1:
        raise ConfigError(f"slice length must be >= 1, got {length}")
    bins = mask.shape[0]
    ps, pe = float(phase_start), float(phase_end)
    span = (pe - ps) % 1.0
    if span < 1e-6:
        span = 1.0
    i = np.arange(length, dtype=np.float64)
    denom = (length - 1) if length > 1 else 1  # one-sample slice: the start phase only
    p = (ps + span * i / denom) % 1.0
    xk = p * bins - 0.5
    k0 = np.floor(xk)
    w = (xk - k0)[:, None]
    k0 = k0.astype(np.int64) % bins
    k1 = (k0 + 1) % bins
    return ((1.0 - w) * mask[k0] + w * mask[k1]).astype(np.float32)


def activation_filter(x, m) -> np.ndarray:
    """filtered = x * m / (sqrt(mean(m**2)) + 1e-6) for a (C, L) window x and its (C, L) slice m
    (also batched (B, C, L): the mean is per window)."""
    x, m = np.asarray(x), np.asarray(m)
    if x.shape != m.shape:
        raise DataError(f"window {x.shape} and mask slice {m.shape} differ in shape")
    axes = tuple(range(m.ndim - 2, m.ndim))
    rms = np.sqrt(np.mean(np.square(m, dtype=np.float64), axis=axes, keepdims=True))
    return (x * m / (rms + 1e-6)).astype(np.float32)


def subject_mask(recordings, threshold: str = "mean", bins: int = 100, design=None) -> np.ndarray:
    """The principal mask of one subject from all its recordings (cycles pooled, equal weight)."""
    recordings = list(recordings)
    if not recordings:
        raise DataError("no recordings given for the subject mask")
    chans = recordings[0].channels
    parts = []
    for rec in recordings:
        if rec.channels != chans:
            raise DataError(f"recording {rec.key} has channels {list(rec.channels)}, expected {list(chans)}")
        lab = gait_labels(rec)
        act = detect_activation(rectified(rec, design), rec.emg_fs, threshold)
        parts.append(cycle_bins(act, lab.cycles, bins))
    return _finite_mask(np.concatenate(parts))
