"""A baseline check that a dataset is learnable: ridge regression from causal EMG envelopes of the
last window to the knee angle at the label sample, trained on one recording and scored on another.

Used by the synthetic-data test and `gaitcast bench data`; a model worth its name must beat it.
"""
from __future__ import annotations

import numpy as np
from gaitcast.data.labels import gait_labels
from gaitcast.data.masks import rectified
from gaitcast.data.windows import WindowSpec, window_starts


def envelope_features(rec, spec=None, points: int = 20):
    from scipy import signal  # deferred: scipy (filter design only; a board runs stored coefficients)


    spec = spec or WindowSpec()
    L, _, H = spec.samples(rec.emg_fs)
    y = rectified(rec)
    env = signal.sosfilt(signal.butter(2, 6, fs=rec.emg_fs, output="sos"), y, axis=0)  # causal, 6 Hz
    lab = gait_labels(rec)
    s = window_starts(y.shape[0], rec.emg_fs, spec, lab.valid)
    step = max(1, L // points)
    X = np.log(np.maximum(np.stack([env[i:i + L:step].ravel() for i in s]), 0) + 1e-4)
    return X, lab.angle[s + L - 1 + H]


def ridge_r2(train, test, alpha: float = 10.0) -> tuple[float, float]:
    """(R², RMSE in degrees) on `test` of a ridge model fitted on `train` (two Recordings)."""
    (Xa, ya), (Xb, yb) = envelope_features(train), envelope_features(test)
    m, sd = Xa.mean(0), Xa.std(0) + 1e-9
    A, B = np.c_[(Xa - m) / sd, np.ones(len(Xa))], np.c_[(Xb - m) / sd, np.ones(len(Xb))]
    w = np.linalg.solve(A.T @ A + alpha * np.eye(A.shape[1]), A.T @ ya)
    err = B @ w - yb
    return float(1 - np.mean(err ** 2) / np.var(yb)), float(np.sqrt(np.mean(err ** 2)))
