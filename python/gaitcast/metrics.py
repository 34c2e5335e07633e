"""Accuracy metrics (paper eqs. 10-12) and the paired test between two models.

All metrics take the true and predicted knee angle in degrees for the same windows:
    RMSE  = sqrt(mean((y - p)^2))
    NRMSE = RMSE / (max(y) - min(y))            (range of the test labels, eq. 11)
    R2    = 1 - sum((y - p)^2) / sum((y - mean(y))^2)
    MAE   = mean(|y - p|)
Aggregation is over subjects: the mean and the (population, ddof=0) standard deviation of the
per-subject values, as the paper's "mean (std)" tables. The paired test is the Wilcoxon signed-rank
test over the subjects both models were evaluated on (the paper reports no test).
"""
from __future__ import annotations

import math

import numpy as np

from gaitcast.errors import DataError

METRICS = ("rmse", "nrmse", "r2", "mae")


def _pair(y_true, y_pred) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y_true, dtype=np.float64).reshape(-1)
    p = np.asarray(y_pred, dtype=np.float64).reshape(-1)
    if y.shape != p.shape:
        raise DataError(f"true and predicted values differ in length ({y.size} vs {p.size}); "
                        "a model must return one prediction per test window")
    if y.size == 0:
        raise DataError("no test windows to score; the test part of the split is empty or too short")
    if not (np.isfinite(y).all() and np.isfinite(p).all()):
        bad = int(np.count_nonzero(~np.isfinite(p)))
        raise DataError(f"non-finite values in the {'predictions' if bad else 'labels'} "
                        f"({bad or int(np.count_nonzero(~np.isfinite(y)))} of {y.size}); "
                        "the model diverged or the labels are undefined there")
    return y, p


def rmse(y_true, y_pred) -> float:
    y, p = _pair(y_true, y_pred)
    return float(np.sqrt(np.mean((y - p) ** 2)))


def mae(y_true, y_pred) -> float:
    y, p = _pair(y_true, y_pred)
    return float(np.mean(np.abs(y - p)))


def nrmse(y_true, y_pred) -> float:
    y, p = _pair(y_true, y_pred)
    span = float(y.max() - y.min())
    if span <= 0:
        raise DataError("NRMSE is undefined: the test labels are constant (range 0)")
    return rmse(y, p) / span


def r2(y_true, y_pred) -> float:
    y, p = _pair(y_true, y_pred)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot <= 0:
        raise DataError("R2 is undefined: the test labels are constant")
    return 1.0 - float(np.sum((y - p) ** 2)) / ss_tot


def scores(y_true, y_pred) -> dict:
    """All four metrics of one set of windows, plus their count."""
    y, p = _pair(y_true, y_pred)
    return {"rmse": rmse(y, p), "nrmse": nrmse(y, p), "r2": r2(y, p), "mae": mae(y, p),
            "n_windows": int(y.size)}


def component_errors(true: dict, pred: dict) -> dict:
    """RMSE of the decoupled components (Table VII): pattern G, amplitude mu and offset sigma.
    `true`/`pred` map "pattern"/"mu"/"sigma" to arrays; components missing from `pred` (a model
    without the decoupling) are left out."""
    out = {}
    for name in ("pattern", "mu", "sigma"):
        if pred.get(name) is not None:
            out[f"{name}_rmse"] = rmse(true[name], pred[name])
    return out


def mean_std(values) -> dict:
    """{"mean", "std", "n"} over finite values (population std, ddof=0); NaN when there are none."""
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


def paired_test(a: dict, b: dict) -> dict:
    """Wilcoxon signed-rank test of per-subject values `a` vs `b` ({subject: value}) over their
    common subjects. Returns n, the median of a - b, the statistic and the two-sided p-value (None
    when fewer than 2 common subjects or all differences are zero: the test is undefined)."""
    from scipy import stats  # deferred: scipy (filter design only; a board runs stored coefficients)

    common = sorted(set(a) & set(b))
    d = np.asarray([a[s] - b[s] for s in common], dtype=np.float64)
    d = d[np.isfinite(d)]
    out = {"n": int(d.size), "median_diff": float(np.median(d)) if d.size else float("nan"),
           "statistic": None, "p": None}
    if d.size < 2 or np.all(d == 0):
        return out
    res = stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided")
    out["statistic"] = float(res.statistic)
    out["p"] = float(res.pvalue)
    return out


def fmt_mean_std(ms: dict, digits: int = 2) -> str:
    """"m (s)" as in the paper's tables; "–" when undefined."""
    if not ms or ms.get("n", 0) == 0 or not math.isfinite(ms.get("mean", float("nan"))):
        return "–"
    return f"{ms['mean']:.{digits}f} ({ms['std']:.{digits}f})"


def accuracy(pred, true) -> dict:
    """Accuracy of what an online session sent: RMSE, NRMSE and R² over the windows where both the
    target and the recorded angle exist. A window whose target was not sent (held, stale) is NaN
    there by design, so non-finite pairs are dropped and counted (`dropped`) instead of raising as
    `scores` does; undefined metrics (fewer than two pairs, constant labels) are NaN."""
    p = np.asarray(pred, dtype=np.float64).reshape(-1)
    t = np.asarray(true, dtype=np.float64).reshape(-1)
    if p.shape != t.shape:
        raise DataError(f"predicted and true angles differ in length ({p.size} vs {t.size})")
    ok = np.isfinite(p) & np.isfinite(t)
    n = int(ok.sum())
    out = {"n": n, "dropped": int(p.size - n), "rmse": math.nan, "nrmse": math.nan, "r2": math.nan}
    if n < 2:
        return out
    y, q = t[ok], p[ok]
    out["rmse"] = rmse(y, q)
    if float(y.max() - y.min()) > 0:
        out["nrmse"] = nrmse(y, q)
        out["r2"] = r2(y, q)
    return out
