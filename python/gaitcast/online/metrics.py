"""Accuracy of the angles a session sent against the recorded angle (eqs. 10-12 of the paper)."""
from __future__ import annotations

import math

import numpy as np


def accuracy(pred, true) -> dict:
    """RMSE (deg), NRMSE (RMSE / range of the true angle) and R² over the finite pairs."""
    p, t = np.asarray(pred, dtype=np.float64), np.asarray(true, dtype=np.float64)
    ok = np.isfinite(p) & np.isfinite(t)
    p, t = p[ok], t[ok]
    if p.size < 2:
        return {"n": int(p.size), "rmse": math.nan, "nrmse": math.nan, "r2": math.nan}
    rmse = float(np.sqrt(np.mean((p - t) ** 2)))
    span = float(t.max() - t.min())
    ss_tot = float(np.sum((t - t.mean()) ** 2))
    return {"n": int(p.size), "rmse": rmse, "nrmse": rmse / span if span > 0 else math.nan,
            "r2": 1.0 - float(np.sum((p - t) ** 2)) / ss_tot if ss_tot > 0 else math.nan}
