"""sEMG envelopes and channel-quality flags for the view, from the raw blocks in emg.bin.

Samples are grouped in bins of 20 ms of stream time. Per bin and channel the store keeps the mean
square after removing the bin's mean (the envelope, shown as a 100 ms moving RMS), the largest
|value| (saturation: at or above the bundle's `quality.saturation_abs`), the non-finite samples
(the runtime repairs them before its filter: "repaired"), and how many samples the channel has
not changed by more than `quality.flat_eps` (flat: at least `quality.flat_s`, the runtime's rule).
"""
from __future__ import annotations

import bisect
import math

import numpy as np

BIN_S = 0.02
SMOOTH_BINS = 5          # 100 ms moving RMS
DISPLAY_EVERY = 2        # bins sent to the page: one in two (40 ms)
FLAG_WINDOW_S = 1.0      # a flag stays up this long after the last bad sample


class EmgStore:
    def __init__(self, n_channels: int, fs_hz: float, speed: float = 1.0, quality: dict | None = None):
        q = quality or {}
        self.c, self.fs, self.speed = int(n_channels), float(fs_hz), float(speed or 1.0)
        self.bin = max(1, int(round(BIN_S * self.fs)))
        self.sat = q.get("saturation_abs")
        self.flat_eps = float(q.get("flat_eps", 0.0) or 0.0)
        self.flat_n = max(2, int(round(float(q.get("flat_s", 0.025) or 0.025) * self.fs)))
        self.t_us: list[float] = []
        self.ms: list[np.ndarray] = []
        self.maxabs: list[np.ndarray] = []
        self.nonfinite: list[np.ndarray] = []
        self.flatrun: list[np.ndarray] = []
        self._pend: list[np.ndarray] = []
        self._pend_n = 0
        self._pend_t = 0.0             # host time of the last pending sample
        self._last = None              # last finite-or-not sample, for the flat run
        self._run = np.zeros(self.c, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.t_us)

    def add(self, start_index: int, t_arrival_us: int, x: np.ndarray) -> None:
        if x.shape[0] == 0:
            return
        self._pend.append(np.array(x, dtype=np.float64))
        self._pend_n += x.shape[0]
        self._pend_t = float(t_arrival_us)
        if self._pend_n < self.bin:
            return
        buf = np.concatenate(self._pend)
        nb = buf.shape[0] // self.bin
        full, rest = buf[:nb * self.bin], buf[nb * self.bin:]
        dt = 1e6 / self.fs / self.speed
        # host time of each bin's last sample: the block's arrival minus the samples after it
        t_last = self._pend_t - (rest.shape[0]) * dt
        for k in range(nb):
            seg = full[k * self.bin:(k + 1) * self.bin]
            self._bin(seg, t_last - (nb - 1 - k) * self.bin * dt)
        self._pend = [rest] if rest.shape[0] else []
        self._pend_n = rest.shape[0]

    def _bin(self, seg: np.ndarray, t_us: float) -> None:
        fin = np.isfinite(seg)
        nonfinite = (~fin).sum(axis=0)
        z = np.where(fin, seg, np.nan)
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(z, axis=0) if fin.any() else np.zeros(self.c)
            ms = np.nanmean((z - mean) ** 2, axis=0)
            maxabs = np.nanmax(np.abs(z), axis=0) if fin.any() else np.full(self.c, np.nan)
        prev = seg[:1] if self._last is None else self._last[None, :]
        d = np.abs(np.diff(np.vstack([prev, seg]), axis=0))
        same = d <= self.flat_eps               # NaN compares False: a repaired sample breaks a run
        for j in range(self.c):
            col = same[:, j]
            if col.all():
                self._run[j] += col.size
            else:
                self._run[j] = col.size - 1 - int(np.flatnonzero(~col)[-1])
        self._last = seg[-1].copy()
        self.t_us.append(t_us)
        self.ms.append(ms)
        self.maxabs.append(maxabs)
        self.nonfinite.append(nonfinite)
        self.flatrun.append(self._run.copy())

    def upto(self, t_us: float) -> int:
        """Number of bins at or before host time t_us."""
        return bisect.bisect_right(self.t_us, t_us)

    def view(self, t_now_us: float, span_s: float, t0_us: float, n: int | None = None) -> dict:
        """The last `span_s` seconds of envelopes up to bin n (all by default) and the flags at its end."""
        n = len(self) if n is None else n
        if n == 0:
            return {"t_s": [], "env_scale": [1.0] * self.c, "env_q": [[] for _ in range(self.c)],
                    "flags": [_no_flags() for _ in range(self.c)], "saturation_check": self.sat is not None}
        lo = bisect.bisect_left(self.t_us, t_now_us - span_s * 1e6, 0, n)
        lo_s = max(0, lo - SMOOTH_BINS + 1)
        fl = min(bisect.bisect_right(self.t_us, self.t_us[n - 1] - FLAG_WINDOW_S * 1e6, 0, n), n - 1)
        lo_s = min(lo_s, fl)
        lo = max(lo, lo_s)
        t = np.asarray(self.t_us[lo_s:n])    # only the bins shown (a long session has many)
        ms = np.vstack(self.ms[lo_s:n])
        k = SMOOTH_BINS
        csum = np.cumsum(np.nan_to_num(ms), axis=0)
        csum = np.vstack([np.zeros((1, self.c)), csum])
        idx = np.arange(lo - lo_s, n - lo_s)
        start = np.maximum(0, idx + 1 - k)
        env = np.sqrt((csum[idx + 1] - csum[start]) / (idx + 1 - start)[:, None])
        # the flags over the last FLAG_WINDOW_S
        nonfin = np.vstack(self.nonfinite[fl:n]).sum(axis=0)
        maxabs = np.nanmax(np.vstack(self.maxabs[fl:n]), axis=0) if n > fl else np.full(self.c, np.nan)
        run = np.vstack(self.flatrun[fl:n]).max(axis=0)
        flags = []
        for j in range(self.c):
            flags.append({
                "saturated": bool(self.sat is not None and np.isfinite(maxabs[j]) and maxabs[j] >= self.sat),
                "flat": bool(run[j] >= self.flat_n),
                "repaired": int(nonfin[j]),
                "rms": _num(env[-1, j]) if env.shape[0] else None,
                "max_abs": _num(maxabs[j]),
            })
        # Sent compactly (10 updates a second to every viewer): every second bin (40 ms, ending
        # at the newest), each channel as integers 0..1000 of its own full scale, -1 for none.
        t_shown = t[lo - lo_s:][::-1][::DISPLAY_EVERY][::-1]
        env = env[::-1][::DISPLAY_EVERY][::-1]
        scale = np.nanmax(env, axis=0) if env.shape[0] else np.zeros(self.c)
        scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
        q = np.where(np.isfinite(env), np.round(env / scale * 1000.0), -1).astype(int)
        return {"t_s": np.round((t_shown - t0_us) / 1e6, 3).tolist(),
                "env_scale": [_num(v) for v in scale], "env_q": q.T.tolist(),
                "flags": flags, "saturation_check": self.sat is not None}


def _no_flags() -> dict:
    return {"saturated": False, "flat": False, "repaired": 0, "rms": None, "max_abs": None}


def _num(v):
    v = float(v)
    if not math.isfinite(v):
        return None
    return float(f"{v:.4g}")
