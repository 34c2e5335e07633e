"""Two small real models on window features, for quick grids and as classical references.

`mean`: predicts the mean training angle (the floor any model must beat).
`ridge`: ridge regression on features of the preprocessed (band-passed, notched, rectified, z-scored)
window: per channel the log mean of `SEGMENTS` consecutive segments (the envelope's shape over the
window) and the waveform length. Normalisation statistics (per-channel EMG z-score, feature mean and
std) come from the training recordings only. The ridge strength is chosen on a validation part cut
from the end of each training recording (the early-stopping analogue; a fixed strength when the
training parts are too short to hold out MIN_VAL_WINDOWS windows). With calibration recordings,
the weights are "fine-tuned" towards the target: refit on the calibration windows with a penalty
pulling them towards the training weights, its strength chosen on the calibration part's last fifth.
"""
from __future__ import annotations

import warnings

import numpy as np

from gaitcast import dsp
from gaitcast.data.labels import gait_labels
from gaitcast.data.windows import WindowSpec, window_starts
from gaitcast.errors import DataError

SEGMENTS = 10
ALPHAS = (0.1, 1.0, 10.0, 100.0, 1000.0)
VAL_FRACTION = 0.2
MIN_VAL_WINDOWS = 10
CALIB_ALPHA_DEFAULT = 100.0
TRAIN_ALPHA_DEFAULT = 10.0


def spec_of(config: dict) -> WindowSpec:
    return WindowSpec(config.get("window_s", 1.0), config.get("stride_s", 0.05), config.get("horizon_s", 0.05))


def labelled_windows(rec, spec: WindowSpec):
    """(starts, angle labels) of every valid window of a recording."""
    lab = gait_labels(rec)
    L, _, H = spec.samples(rec.emg_fs)
    s = window_starts(rec.emg.shape[0], rec.emg_fs, spec, lab.valid)
    return s, lab.angle[s + L - 1 + H]


def features(x: np.ndarray, starts: np.ndarray, L: int) -> np.ndarray:
    """(N, C * (SEGMENTS + 1)) features of the windows [s, s + L) of a preprocessed (n, C) signal."""
    n, C = x.shape
    cs = np.vstack([np.zeros((1, C)), np.cumsum(x, axis=0, dtype=np.float64)])
    wl = np.vstack([np.zeros((1, C)), np.cumsum(np.abs(np.diff(x, axis=0, prepend=x[:1])), axis=0, dtype=np.float64)])
    edges = np.linspace(0, L, SEGMENTS + 1).astype(np.int64)
    parts = []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = (cs[starts + b] - cs[starts + a]) / (b - a)
        parts.append(np.log(np.abs(seg) + 1e-3))
    parts.append(np.log((wl[starts + L] - wl[starts + 1]) / (L - 1) + 1e-3))
    return np.concatenate(parts, axis=1)


def _ridge(X, y, alpha, w0=None):
    """argmin |X w - y|^2 + alpha |w - w0|^2 (last column of X is the intercept, unpenalised)."""
    d = X.shape[1]
    P = alpha * np.eye(d)
    P[-1, -1] = 0.0
    w0 = np.zeros(d) if w0 is None else w0
    return np.linalg.solve(X.T @ X + P, X.T @ y + P @ w0)


class _Prep:
    def __init__(self, train, design):
        self.design = design
        raws = [dsp.preprocess(r.emg, design) for r in train]
        allx = np.concatenate(raws)
        self.mean, self.std = allx.mean(axis=0), allx.std(axis=0) + 1e-9

    def __call__(self, rec):
        return (dsp.preprocess(rec.emg, self.design) - self.mean) / self.std


class RidgeModel:
    def __init__(self, prep, f_mean, f_std, w, L, alpha, alpha_calib):
        self.prep, self.f_mean, self.f_std, self.w, self.L = prep, f_mean, f_std, w, L
        self.alpha, self.alpha_calib = alpha, alpha_calib

    def design_matrix(self, x, starts):
        F = (features(x, starts, self.L) - self.f_mean) / self.f_std
        return np.hstack([F, np.ones((F.shape[0], 1))])

    def predict(self, rec, starts):
        starts = np.asarray(starts, np.int64)
        return {"angle": self.design_matrix(self.prep(rec), starts) @ self.w}

    def state(self):
        return {"emg_mean": self.prep.mean, "emg_std": self.prep.std, "feature_mean": self.f_mean,
                "feature_std": self.f_std, "weights": self.w, "alpha": self.alpha,
                "alpha_calib": self.alpha_calib}


def _windows_of(recs, spec, prep, L, log=None):
    """Per recording: (features, labels), split into fit and validation parts (last VAL_FRACTION)."""
    fit_F, fit_y, val_F, val_y = [], [], [], []
    for r in recs:
        try:
            s, y = labelled_windows(r, spec)
        except DataError as exc:  # a short calibration part may hold no complete gait cycle
            if log:
                log(f"ridge: skipped {r.key}: {exc}")
            continue
        if s.size == 0:
            continue
        F = features(prep(r), s, L)
        cut = int(round((1 - VAL_FRACTION) * s.size))
        # A window-length gap keeps validation windows from sharing samples with fit windows.
        gap = int(np.searchsorted(s, s[cut - 1] + L)) if cut > 0 else 0
        fit_F.append(F[:cut]); fit_y.append(y[:cut])
        val_F.append(F[gap:]); val_y.append(y[gap:])
    if not fit_F:
        return None
    return (np.concatenate(fit_F), np.concatenate(fit_y), np.concatenate(val_F), np.concatenate(val_y))


def fit_ridge(task):
    spec = spec_of(task.config)
    r0 = task.train[0]
    L, _, _ = spec.samples(r0.emg_fs)
    with warnings.catch_warnings():  # the 0.45 fs clamp of the upper band edge is expected here
        warnings.simplefilter("ignore", UserWarning)
        design = dsp.design_chain(r0.emg_fs, band=(20.0, min(450.0, 0.45 * r0.emg_fs)))
    prep = _Prep(task.train, design)
    parts = _windows_of(task.train, spec, prep, L, task.log)
    if parts is None:
        raise DataError("no labelled training windows: the training recordings have no gait cycles "
                        "long enough for one window")
    Ft, yt, Fv, yv = parts
    f_mean, f_std = Ft.mean(axis=0), Ft.std(axis=0) + 1e-9
    add1 = lambda F: np.hstack([(F - f_mean) / f_std, np.ones((F.shape[0], 1))])  # noqa: E731
    Xt, Xv = add1(Ft), add1(Fv)
    if len(yv) < MIN_VAL_WINDOWS:
        # Training parts too short to hold some out (e.g. within-subject folds of a short
        # recording): a fixed, moderate strength instead of a choice made on a handful of windows.
        alpha = TRAIN_ALPHA_DEFAULT
        task.log(f"ridge: only {len(yv)} validation windows; fixed alpha {alpha}")
    else:
        errs = [np.sqrt(np.mean((Xv @ _ridge(Xt, yt, a) - yv) ** 2)) for a in ALPHAS]
        alpha = ALPHAS[int(np.argmin(errs))]
    w = _ridge(np.vstack([Xt, Xv]) if len(yv) else Xt, np.concatenate([yt, yv]) if len(yv) else yt, alpha)
    alpha_c = None
    calib = _windows_of(task.calib, spec, prep, L, task.log) if task.calib else None
    if task.calib and calib is None:
        task.log("ridge: the calibration part has no labelled window; no fine-tuning")
    if calib is not None:
        Fc, yc, Fcv, ycv = calib
        Xc, Xcv = add1(Fc), add1(Fcv)
        if len(ycv) < MIN_VAL_WINDOWS:
            # Too short a calibration part to hold some of it out: a fixed, moderate pull.
            alpha_c = CALIB_ALPHA_DEFAULT
            task.log(f"ridge: calibration part too short for validation ({len(ycv)} windows)")
        else:
            # Larger alpha = stay closer to the training weights; inf = no fine-tuning.
            cands = (*ALPHAS, 1e4, 1e5, np.inf)
            errs = [np.sqrt(np.mean((Xcv @ (w if np.isinf(a) else _ridge(Xc, yc, a, w)) - ycv) ** 2))
                    for a in cands]
            alpha_c = float(cands[int(np.argmin(errs))])
        if np.isfinite(alpha_c):
            w = _ridge(np.vstack([Xc, Xcv]), np.concatenate([yc, ycv]), alpha_c, w)
    task.log(f"ridge: alpha {alpha}, calibration alpha {alpha_c}")
    return RidgeModel(prep, f_mean, f_std, w, L, float(alpha), alpha_c)


class MeanModel:
    def __init__(self, value):
        self.value = float(value)

    def predict(self, rec, starts):
        return {"angle": np.full(len(starts), self.value)}

    def state(self):
        return {"mean_angle": self.value}


def fit_mean(task):
    spec = spec_of(task.config)
    ys = [labelled_windows(r, spec)[1] for r in task.train]
    y = np.concatenate(ys) if ys else np.zeros(0)
    if y.size == 0:
        raise DataError("no labelled training windows to average")
    return MeanModel(y.mean())
