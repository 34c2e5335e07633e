"""Knee-angle labels for calibration's walk, from a second LSL stream or from a file."""
from __future__ import annotations

import threading

import numpy as np

from gaitcast.errors import ConfigError, DataError
from gaitcast.online.lsl_env import import_pylsl
from gaitcast.online.sources.replay import load_recording


class LslAngleLabels:
    """Collects an angle stream (e.g. `gaitcast lsl-replay --with-angle`'s NAME-angle) in the
    background and, called with the walk's EMG timestamps, interpolates the angle at them."""

    def __init__(self, name: str, timeout_s: float = 5.0, lsl_config=None):
        pylsl = import_pylsl(lsl_config)
        found = pylsl.resolve_byprop("name", name, 1, timeout_s)
        if not found:
            raise ConfigError(f"labels lsl:{name}: no LSL stream of that name on this machine within "
                              f"{timeout_s:g} s (lsl-replay publishes NAME-angle with --with-angle)")
        self._inlet = pylsl.StreamInlet(found[0], max_buflen=120)
        if self._inlet.info().channel_count() != 1:
            raise ConfigError(f"labels lsl:{name}: expected one channel (knee angle, deg)")
        self._inlet.open_stream(timeout=timeout_s)
        self._ts, self._v, self._stop = [], [], threading.Event()
        self._th = threading.Thread(target=self._pull, daemon=True)
        self._th.start()

    def _pull(self):
        while not self._stop.is_set():
            x, ts = self._inlet.pull_chunk(timeout=0.2, max_samples=1024)
            if ts:
                self._ts.extend(ts)
                self._v.extend(v[0] for v in x)

    def __call__(self, first: int, n: int, stamps):
        if not stamps:
            raise ConfigError("labels from LSL need an LSL sEMG source (its timestamps align them)")
        t = np.concatenate(stamps)[:n]
        self._stop.set()
        self._th.join(2)
        ts, v = np.asarray(self._ts), np.asarray(self._v, np.float64)
        if ts.size < 2 or ts[0] > t[0] or ts[-1] < t[-1]:
            raise DataError("labels: the angle stream does not cover the walk (started late or stopped); "
                            "start the angle stream before calibrating")
        return np.interp(t, ts, v), None     # one value per EMG sample: on the EMG timeline


class FileLabels:
    """The angle of a recording file, from the walk's first stream sample on (the file is the
    recording being streamed, e.g. a replay through LSL)."""

    def __init__(self, path: str, key: str | None = None):
        self.rec = load_recording(path, key)

    def __call__(self, first: int, n: int, stamps):
        r = self.rec
        a0 = int(round(first / r.emg_fs * r.angle_fs))
        a1 = a0 + int(round(n / r.emg_fs * r.angle_fs))
        if a1 > r.angle.size:
            raise DataError(f"labels: {r.key} ends before the walk does")
        return np.asarray(r.angle[a0:a1], np.float64), float(r.angle_fs)
