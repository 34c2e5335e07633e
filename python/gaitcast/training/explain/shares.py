"""Per-muscle shares of the total absolute contribution, by gait phase (paper Fig. 11). numpy only.

Stance and swing come from the gait-cycle labels: a gaitcast cycle runs from one swing-phase knee
flexion peak to the next (data/labels.py). Heel strike is taken as the knee's extension minimum in
the first 45 % of that cycle (terminal swing ends in near-full extension at heel strike); stance is
the 60 % of the cycle's duration after heel strike, swing the remaining 40 % (the textbook 60/40
split of walking, Perry & Burnfield). A prediction's phase is the phase of its label sample (the
angle 50 ms after the window).
"""
from __future__ import annotations

import numpy as np

from gaitcast.errors import DataError

STANCE_FRACTION = 0.6
HEEL_STRIKE_SEARCH = 0.45


def stance_mask(labels, idx) -> np.ndarray:
    """(len(idx),) True where the label samples idx fall in stance, False in swing; samples outside
    accepted cycles are False and reported by `in_cycle`."""
    st, ok = _phase_of(labels, idx)
    return st & ok


def in_cycle(labels, idx) -> np.ndarray:
    return _phase_of(labels, idx)[1]


def _phase_of(labels, idx):
    idx = np.asarray(idx, np.int64)
    cyc = np.asarray(labels.cycles, np.int64).reshape(-1, 2)
    stance = np.zeros(idx.size, bool)
    ok = np.zeros(idx.size, bool)
    if cyc.shape[0] == 0:
        return stance, ok
    ang = np.asarray(labels.angle, np.float64)
    for s, e in cyc:
        n = e - s
        seg = ang[s: s + max(1, int(HEEL_STRIKE_SEARCH * n))]
        hs = s + int(np.nanargmin(seg)) if np.isfinite(seg).any() else s
        sel = (idx >= s) & (idx < e)
        psi = ((idx[sel] - hs) / n) % 1.0
        stance[sel] = psi < STANCE_FRACTION
        ok[sel] = True
    return stance, ok


def channel_totals(contrib) -> np.ndarray:
    """(N, C) absolute contribution of each channel to each window's prediction: |sum over the
    window's samples| (by summation-to-delta, a channel's contribution is the sum of its samples').
    Summing per-sample absolute values instead would count sample-level fluctuations whose
    contributions cancel, and favours noisy channels the prediction does not depend on."""
    c = np.asarray(contrib)
    if c.ndim != 3:
        raise DataError(f"contributions must be (N, C, L), got shape {c.shape}")
    return np.abs(c.sum(axis=2))


def shares(totals, select=None) -> np.ndarray:
    """(C,) each channel's share of the total absolute contribution over the selected windows;
    sums to 1 (NaN when nothing is selected or every contribution is zero)."""
    t = np.asarray(totals, np.float64)
    if select is not None:
        t = t[np.asarray(select, bool)]
    per = t.sum(axis=0)
    tot = per.sum()
    return per / tot if tot > 0 else np.full(per.shape, np.nan)
