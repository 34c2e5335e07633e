"""Sliding windows over a recording, as views (paper: 1 s windows every 50 ms, labels 50 ms ahead).

Window = samples [s, s + L) with L = round(window_s * fs). Its label sample is s + L - 1 + H with
H = round(horizon_s * fs); the timing labels are phase[s] (start) and phase[s + L - 1] (end).
`numpy.lib.stride_tricks.sliding_window_view` gives every window of a 3-minute trial at once without
copying; only the batch a model actually reads is materialised.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from gaitcast.errors import ConfigError, DataError


@dataclass(frozen=True)
class WindowSpec:
    window_s: float = 1.0
    stride_s: float = 0.05
    horizon_s: float = 0.05

    def __post_init__(self):
        for name in ("window_s", "stride_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0 seconds, got {getattr(self, name)}")
        if not self.horizon_s >= 0:
            raise ConfigError(f"horizon_s must be >= 0 seconds, got {self.horizon_s}")

    def samples(self, fs: float) -> tuple[int, int, int]:
        """(L, stride, H) in samples at `fs`."""
        L, S, H = round(self.window_s * fs), round(self.stride_s * fs), round(self.horizon_s * fs)
        if L < 2 or S < 1:
            raise ConfigError(f"window {self.window_s} s / stride {self.stride_s} s are too short at {fs} Hz")
        return L, S, H


def window_starts(n: int, fs: float, spec: WindowSpec = WindowSpec(), valid=None) -> np.ndarray:
    """Start indices of the windows of an n-sample recording: first at 0, then every stride, keeping
    only windows whose start, end and label sample are inside the recording (and valid, if given)."""
    L, S, H = spec.samples(fs)
    last = n - L - H  # label sample s + L - 1 + H must be <= n - 1
    if last < 0:
        return np.zeros(0, np.int64)
    s = np.arange(0, last + 1, S, dtype=np.int64)
    if valid is not None:
        v = np.asarray(valid, dtype=bool)
        if v.shape != (n,):
            raise DataError(f"valid mask has shape {v.shape}, expected ({n},)")
        s = s[v[s] & v[s + L - 1] & v[s + L - 1 + H]]
    return s


def window_view(x: np.ndarray, L: int) -> np.ndarray:
    """All windows of an (n, C) array as a read-only (n - L + 1, C, L) view (channels first)."""
    x = np.asarray(x)
    if x.ndim != 2 or x.shape[0] < L:
        raise DataError(f"need an (n, C) array with n >= {L} for {L}-sample windows, got {x.shape}")
    return sliding_window_view(x, L, axis=0)


@dataclass
class Windows:
    """The windows of one preprocessed recording and their labels.

    `x` is the (n - L + 1, C, L) view; `starts` the chosen start indices; label arrays are (N,).
    `batch(idx)` copies only the requested windows into a (B, C, L) float32 array.
    """

    x: np.ndarray
    starts: np.ndarray
    L: int
    H: int
    angle: np.ndarray
    pattern: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    phase_start: np.ndarray
    phase_end: np.ndarray

    def __len__(self) -> int:
        return int(self.starts.size)

    def batch(self, idx) -> np.ndarray:
        return np.ascontiguousarray(self.x[self.starts[idx]], dtype=np.float32)

    @property
    def label_index(self) -> np.ndarray:
        return self.starts + self.L - 1 + self.H


def make_windows(x: np.ndarray, labels, fs: float, spec: WindowSpec = WindowSpec()) -> Windows:
    """Windows of a preprocessed (n, C) recording `x` with its `GaitLabels` (same timeline)."""
    n = x.shape[0]
    if labels.valid.shape != (n,):
        raise DataError(f"labels cover {labels.valid.size} samples but the EMG has {n}; "
                        "compute labels on the EMG timeline (gait_labels)")
    L, _, H = spec.samples(fs)
    s = window_starts(n, fs, spec, labels.valid)
    j = s + L - 1 + H
    return Windows(window_view(x, L), s, L, H, labels.angle[j], labels.pattern[j], labels.mu[j],
                   labels.sigma[j], labels.phase[s], labels.phase[s + L - 1])
