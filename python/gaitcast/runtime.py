"""`gaitcast.Runtime`: the C++ real-time predictor over a model bundle (docs/bundle.md).

    rt = gaitcast.Runtime("bundle/")
    preds = rt.process(block)          # block: (n, C) float32 raw sEMG, any n
    preds["angle_deg"], preds["flags"], preds["total_ns"], ...

`process` returns a numpy structured array with one record per stride boundary crossed
(`PREDICTION_FIELDS`). ONNX Runtime is the onnxruntime wheel's library unless GAITCAST_ORT_LIBRARY
names another; the C++ core loads it by path (telemetry off, set before it loads).
"""
from __future__ import annotations

import os
from enum import IntFlag
from pathlib import Path

import numpy as np

import gaitcast  # noqa: F401  (sets ORT_DISABLE_TELEMETRY before any ONNX Runtime loads)
from gaitcast import _core
from gaitcast.ort import library_path
from gaitcast.errors import BundleError, ConfigError, DataError
import json

_rt = _core.runtime

FLAGS: dict[str, int] = dict(_rt.FLAGS)
# The prediction flag bits, named once (their values come from the C++ core: prediction.hpp).
PredictionFlag = IntFlag("PredictionFlag", FLAGS)
# Any of these: the prediction is not from a clean window (docs/bundle.md).
NOT_CLEAN = (PredictionFlag.NONFINITE_OUTPUT | PredictionFlag.HELD | PredictionFlag.NONFINITE_INPUT
             | PredictionFlag.FLAT | PredictionFlag.SATURATED | PredictionFlag.GAP)
PREDICTION_DTYPE = np.dtype(_rt.prediction_dtype)
PREDICTION_FIELDS = PREDICTION_DTYPE.names
SCHEMA_VERSION: int = int(_rt.SCHEMA_VERSION)


def flag_names(value: int) -> list[str]:
    """The names of the flags set in `value` (e.g. ['HELD', 'GAP'])."""
    return [name for name, bit in FLAGS.items() if int(value) & bit]


class Runtime:
    """A loaded bundle: filter chain, window ring, two ONNX Runtime sessions, safety (all C++).

    Raises BundleError (naming the file and the problem) for a bad bundle; never half-loaded.
    One Runtime serves one stream from one thread at a time: while a Loop drives it, feed samples
    through `Loop.push` and read `Loop.stats()`, not `process()`.
    """
    def __init__(self, bundle: str | os.PathLike, library: str | None = None):
        bundle = Path(bundle)
        if not bundle.is_dir():
            raise BundleError(f"bundle {bundle}: not a folder (write one with `gaitcast export`)")
        self.bundle = bundle
        self.library = library or library_path()
        self._impl = _rt.Runtime(str(bundle), self.library)

        self.manifest = json.loads((bundle / "manifest.json").read_text())

    channels = property(lambda self: self._impl.channels)
    window_length = property(lambda self: self._impl.window_length)
    stride = property(lambda self: self._impl.stride)
    fs = property(lambda self: self._impl.fs_hz)
    samples_seen = property(lambda self: self._impl.samples_seen)
    channel_names = property(lambda self: list(self.manifest["channels"]))

    def process(self, block, first_counter: int | None = None, first_time_s: float | None = None) -> np.ndarray:
        """Feed (n, C) raw float32 samples; returns the predictions of the boundaries crossed.

        first_counter / first_time_s: the block's first sample's counter / timestamp when the source
        has them (gaps are detected, counted and flagged)."""
        block = np.asarray(block)
        if block.ndim != 2 or block.shape[1] != self.channels:
            raise DataError(f"Runtime.process: expected raw samples of shape (n, {self.channels}) "
                            f"(channels {self.channel_names}), got {block.shape}")
        if block.dtype != np.float32:
            block = block.astype(np.float32)
        return self._impl.process(np.ascontiguousarray(block), first_counter, first_time_s)

    def reset(self) -> None:
        self._impl.reset()

    def histograms(self) -> dict:
        """Per stage (filter, timing, masking, model, safety, total): count, p50/p99/p999/max/mean ns."""
        return self._impl.histograms()

    def seed_safety(self, angle_deg: float) -> None:
        """The joint's measured angle (the device's, at ENABLE): the next safe angle is rate limited
        from it instead of passing the first prediction through. Safe while a Loop runs."""
        self._impl.seed_safety(float(angle_deg))

    def reset_histograms(self) -> None:
        self._impl.reset_histograms()

    def counters(self) -> dict:
        return self._impl.counters()

    def last_window(self) -> np.ndarray:
        """The last hop's preprocessed window (C, L)."""
        return self._impl.last_window()

    def last_model_input(self) -> np.ndarray:
        """The last hop's main-model input (C, L): the window after the activation filter."""
        return self._impl.last_model_input()

    def loop(self, sink=None, period_s: float = 0.05, queue_s: float = 2.0, realtime_priority: int = 80,
             lock_memory: bool = False, wake_on_data: bool = False, cpu: int = -1,
             watchdog_margin_s: float = 0.005) -> "Loop":
        """A fixed-period loop over this runtime (see Loop)."""
        return Loop(self, sink, period_s, queue_s, realtime_priority, lock_memory, wake_on_data, cpu,
                    watchdog_margin_s)


class Loop:
    """The online loop (C++ thread): every `period_s` on absolute monotonic deadlines it drains the
    sample queue, runs the runtime and calls `sink(prediction_record)` for each prediction (on the
    loop's thread). `push(block)` queues raw samples from any thread. SCHED_FIFO and mlockall are
    used when permitted; `stats()` says whether they were and why not. With `wake_on_data` a cycle
    starts as soon as the sample completing its stride boundary is pushed; the deadline (one period
    after start, then a period plus `watchdog_margin_s` after the block that completed the previous
    boundary) is a watchdog that runs the cycle without it (`late_data`).
    `cpu` pins the loop's thread to one CPU."""
    def __init__(self, runtime: Runtime, sink=None, period_s: float = 0.05, queue_s: float = 2.0,
                 realtime_priority: int = 80, lock_memory: bool = False, wake_on_data: bool = False,
                 cpu: int = -1, watchdog_margin_s: float = 0.005):
        cap = max(1, int(round(queue_s * runtime.fs)))
        self.runtime = runtime
        self._impl = _rt.Loop(runtime._impl, cap, sink, period_s, realtime_priority, lock_memory,
                              wake_on_data, cpu, watchdog_margin_s)

    def push(self, block) -> int:
        return self._impl.push(np.ascontiguousarray(block, dtype=np.float32))

    def start(self) -> None:
        self._impl.start()

    def stop(self) -> None:
        self._impl.stop()

    def run(self, cycles: int) -> None:
        """Run `cycles` periods on the calling thread (blocks)."""
        self._impl.run(cycles)

    running = property(lambda self: self._impl.running)
    dropped = property(lambda self: self._impl.dropped)

    def stats(self) -> dict:
        return self._impl.stats()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()
