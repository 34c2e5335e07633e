"""Decoupled gait labels (paper Section II-A): gait cycles, pattern G, amplitude mu, offset sigma, phase.

A gait cycle runs from one swing-phase knee-flexion peak to the next. Per cycle
    theta_peak = max, theta_valley = min of the angle over the cycle's samples,
    mu = (theta_peak - theta_valley) / 2,  sigma = (theta_peak + theta_valley) / 2,
and per sample G = (theta - sigma) / mu in [-1, 1] and phase = (i - b_k) / (b_{k+1} - b_k) in [0, 1).
Everything here is on the EMG timeline. Samples outside an accepted cycle are NaN with valid False,
so nothing downstream can use a label that was never defined.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitcast.errors import DataError

# Plausible stride durations for walking (s). Why these: even slow treadmill walking at 1.5 km/h
# stays under ~2.5 s per stride, and no walking stride is shorter than ~0.6 s.
MIN_CYCLE_S = 0.6
MAX_CYCLE_S = 2.5
# A cycle must be within this factor band of the recording's median cycle (pauses, missed peaks).
REL_CYCLE_BAND = (0.6, 1.6)


@dataclass
class GaitLabels:
    """Per-sample labels on the EMG timeline (all arrays (n,)), and the cycles behind them."""

    angle: np.ndarray
    pattern: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    phase: np.ndarray
    valid: np.ndarray
    boundaries: np.ndarray
    cycles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))  # accepted [start, end)
    peaks: np.ndarray = field(default_factory=lambda: np.zeros(0))     # theta_peak per accepted cycle
    valleys: np.ndarray = field(default_factory=lambda: np.zeros(0))   # theta_valley per accepted cycle
    rejected: dict = field(default_factory=dict)                        # reason -> number of intervals

    @property
    def n_cycles(self) -> int:
        return int(self.cycles.shape[0])


def angle_on_emg_timeline(rec) -> np.ndarray:
    """The knee angle resampled at the EMG sample times (linear interpolation; both streams start at
    t = 0). EMG samples after the angle's last sample are NaN (no label there)."""
    n = rec.emg.shape[0]
    if rec.angle_fs == rec.emg_fs and rec.angle.size >= n:
        return rec.angle[:n].astype(np.float64, copy=True)
    t_emg = np.arange(n) / rec.emg_fs
    t_ang = np.arange(rec.angle.size) / rec.angle_fs
    return np.interp(t_emg, t_ang, rec.angle, left=np.nan, right=np.nan)


def _fill_nan(x: np.ndarray) -> np.ndarray:
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    idx = np.arange(x.size)
    y = x.copy()
    y[bad] = np.interp(idx[bad], idx[~bad], x[~bad])
    return y


def detect_gait_cycles(angle, fs: float, min_cycle_s: float = MIN_CYCLE_S,
                       max_cycle_s: float = MAX_CYCLE_S) -> np.ndarray:
    """Sample indices of the swing-phase flexion peaks (cycle k = [b[k], b[k+1])).

    Robust to noise (peaks are found on a 6 Hz zero-phase low-passed copy, then placed at the raw
    maximum nearby), to double peaks (peaks closer than `min_cycle_s` keep the higher one) and to the
    smaller stance-phase flexion peak (prominence at least 35 % of the angle's 1-99 % range).
    Standing pauses contain no peak; the long interval spanning one is rejected by `decouple`.
    Returns an empty array when the angle does not move like walking.
    """
    from scipy import signal  # deferred: scipy (filter design only; a board runs stored coefficients)

    x = np.asarray(angle, dtype=np.float64).reshape(-1)
    if fs <= 0:
        raise DataError(f"sampling rate must be positive, got {fs}")
    if np.count_nonzero(np.isfinite(x)) < 2:
        return np.zeros(0, np.int64)
    x = _fill_nan(x)
    lo, hi = np.percentile(x, [1, 99])
    span = hi - lo
    if span < 10.0 or x.size < int(min_cycle_s * fs) * 2:
        return np.zeros(0, np.int64)
    smooth = x
    if fs > 15 and x.size > 30:
        sos = signal.butter(2, 6.0, fs=fs, output="sos")
        smooth = signal.sosfiltfilt(sos, x)
    peaks, _ = signal.find_peaks(smooth, prominence=max(0.35 * span, 8.0),
                                 distance=max(1, int(min_cycle_s * fs)))
    # Place each peak at the raw signal's maximum within +-50 ms (low-pass shifts sharp peaks).
    half = max(1, int(0.05 * fs))
    refined = []
    for p in peaks:
        a, b = max(0, p - half), min(x.size, p + half + 1)
        refined.append(a + int(np.argmax(x[a:b])))
    out = np.unique(np.asarray(refined, dtype=np.int64))
    if out.size > 1:  # refinement may pull two peaks together: keep the higher one
        keep = [out[0]]
        for p in out[1:]:
            if p - keep[-1] < min_cycle_s * fs:
                if x[p] > x[keep[-1]]:
                    keep[-1] = p
            else:
                keep.append(p)
        out = np.asarray(keep, dtype=np.int64)
    return out


def _still_mask(x: np.ndarray, win: int, tol: float) -> np.ndarray:
    """True where the angle stays within `tol` degrees over a `win`-sample window (standing)."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d  # deferred: scipy (filter design only; a board runs stored coefficients)

    win = max(3, int(win))
    rng = maximum_filter1d(x, win) - minimum_filter1d(x, win)
    return rng < tol


def plausible_cycles(angle, boundaries, fs: float | None = None) -> tuple[np.ndarray, dict]:
    """Which intervals [b[k], b[k+1]) are real gait cycles, and counts of the rejected ones by reason.

    Rejected: NaN inside; duration outside 0.6-1.6 x the median interval (or outside 0.6-2.5 s when
    `fs` is given); a standing stretch inside (the angle still for half a median cycle); a flat
    cycle (mu < 1 degree).
    """
    x = np.asarray(angle, dtype=np.float64)
    b = np.asarray(boundaries, dtype=np.int64)
    if b.size < 2:
        return np.zeros(0, bool), {}
    lens = np.diff(b)
    if np.any(lens <= 0) or b[0] < 0 or b[-1] > x.size:
        raise DataError("gait-cycle boundaries must be increasing sample indices inside the recording")
    med = float(np.median(lens))
    reasons = {}
    ok = np.ones(lens.size, bool)

    def reject(mask, why):
        mask = mask & ok
        if mask.any():
            reasons[why] = reasons.get(why, 0) + int(mask.sum())
            ok[mask] = False

    reject((lens < REL_CYCLE_BAND[0] * med) | (lens > REL_CYCLE_BAND[1] * med), "duration far from the median")
    if fs is not None:
        reject((lens < MIN_CYCLE_S * fs) | (lens > MAX_CYCLE_S * fs), "implausible duration")
    finite = np.isfinite(x)
    cum_bad = np.concatenate([[0], np.cumsum(~finite)])
    reject(cum_bad[b[1:]] - cum_bad[b[:-1]] > 0, "NaN in the angle")
    xf = _fill_nan(x) if not finite.all() else x
    lo, hi = np.percentile(xf, [1, 99])
    still = _still_mask(xf, 0.5 * med, max(1.0, 0.03 * (hi - lo)))
    cum_still = np.concatenate([[0], np.cumsum(still)])
    reject(cum_still[b[1:]] - cum_still[b[:-1]] > 0, "standing pause")
    return ok, reasons


def decouple(angle, boundaries, fs: float | None = None) -> GaitLabels:
    """Decoupled labels from the angle and its cycle boundaries (see module docstring)."""
    x = np.asarray(angle, dtype=np.float64).reshape(-1)
    b = np.asarray(boundaries, dtype=np.int64).reshape(-1)
    n = x.size
    nan = np.full(n, np.nan)
    pattern, mu, sigma, phase = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    valid = np.zeros(n, bool)
    ok, reasons = plausible_cycles(x, b, fs)
    cycles, peaks, valleys = [], [], []
    for k in np.flatnonzero(ok):
        s, e = int(b[k]), int(b[k + 1])
        seg = x[s:e]
        pk, vl = float(seg.max()), float(seg.min())
        m = (pk - vl) / 2.0
        if m < 1.0:
            reasons["flat cycle"] = reasons.get("flat cycle", 0) + 1
            continue
        sg = (pk + vl) / 2.0
        mu[s:e], sigma[s:e] = m, sg
        pattern[s:e] = (seg - sg) / m
        phase[s:e] = np.arange(e - s) / (e - s)
        valid[s:e] = True
        cycles.append((s, e))
        peaks.append(pk)
        valleys.append(vl)
    return GaitLabels(x, pattern, mu, sigma, phase, valid, b,
                      np.asarray(cycles, np.int64).reshape(-1, 2), np.asarray(peaks), np.asarray(valleys),
                      reasons)


def gait_labels(rec) -> GaitLabels:
    """Labels of a `Recording` on its EMG timeline. A recording without gait is a DataError."""
    angle = angle_on_emg_timeline(rec)
    b = detect_gait_cycles(angle, rec.emg_fs)
    lab = decouple(angle, b, rec.emg_fs)
    if lab.n_cycles == 0:
        fin = angle[np.isfinite(angle)]
        rng = float(np.ptp(fin)) if fin.size else float("nan")
        raise DataError(f"recording {rec.key}: no gait cycles found ({b.size} flexion peaks, angle range "
                        f"{rng:.1f} deg{', rejected: ' + str(lab.rejected) if lab.rejected else ''}); "
                        "is this walking with a knee angle in degrees, flexion positive?")
    if lab.rejected.get("NaN in the angle"):
        warnings.warn(f"recording {rec.key}: {lab.rejected['NaN in the angle']} gait cycle(s) dropped "
                      "because the knee angle has NaN in them", stacklevel=2)
    return lab
