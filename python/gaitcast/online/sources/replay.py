"""Replay a recorded trial as if an amplifier were streaming it.

Block k (samples [k·B, (k+1)·B)) becomes available at t0 + (k+1)·B/fs/speed on absolute deadlines
of the monotonic clock, so pacing never drifts however long the replay runs; `speed` > 1 replays
faster, `speed=inf` as fast as the reader takes it. Fault injection for tests and demos: a stall
(no data for a while, then the backlog at once, as a USB amplifier does) and a NaN burst.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaitcast.data import load_dataset
from gaitcast.clock import host_us, sleep_until_us
from gaitcast.online.errors import SourceError
from gaitcast.online.sources.base import SampleBlock, Source


@dataclass
class ReplayFaults:
    """Times in stream seconds. stall: no block is delivered in [stall_at_s, +stall_s), then
    the held-back blocks arrive together. nan: samples in [nan_at_s, +nan_s) are NaN on channel 0."""

    stall_at_s: float | None = None
    stall_s: float = 0.0
    nan_at_s: float | None = None
    nan_s: float = 0.0


def load_recording(path, key: str | None = None):
    """One recording from any dataset path gaitcast reads; `key` is SUBJECT/TRIAL."""
    ds = load_dataset(path)
    recs = list(ds)
    if not recs:
        raise SourceError(f"replay: {path} holds no recordings")
    if key is None:
        if len(recs) > 1:
            raise SourceError(f"replay: {path} holds {len(recs)} recordings "
                              f"({', '.join(r.key for r in recs[:6])}{', ...' if len(recs) > 6 else ''}); "
                              "pick one with replay:PATH?recording=SUBJECT/TRIAL")
        return recs[0]
    for r in recs:
        if r.key == key:
            return r
    raise SourceError(f"replay: {path} has no recording {key!r}; it has "
                      f"{', '.join(r.key for r in recs[:10])}")


class ReplaySource(Source):
    def __init__(self, recording, speed: float = 1.0, block_ms: float = 10.0,
                 faults: ReplayFaults | None = None, name: str | None = None,
                 start_s: float = 0.0, duration_s: float | None = None):
        if not (speed > 0):
            raise SourceError(f"replay: speed must be > 0 (1 = real time, inf = as fast as possible), got {speed}")
        if not (block_ms > 0):
            raise SourceError(f"replay: block_ms must be > 0, got {block_ms}")
        self.recording = recording
        self.name = name or f"replay:{recording.key}"
        self.channels = tuple(recording.channels)
        self.fs = float(recording.emg_fs)
        meta = recording.meta if isinstance(recording.meta, dict) else {}
        self.units = meta.get("emg_units") or meta.get("units") or ""
        self.speed = float(speed)
        self.block = max(1, int(round(block_ms * self.fs / 1000.0)))
        i0 = int(round(start_s * self.fs))
        i1 = recording.emg.shape[0] if duration_s is None else min(
            recording.emg.shape[0], i0 + int(round(duration_s * self.fs)))
        if i0 < 0 or i1 - i0 < self.block:
            raise SourceError(f"replay: the chosen span [{start_s} s, +{duration_s} s] of "
                              f"{recording.key} ({recording.duration_s:.1f} s) is empty")
        self._emg = recording.emg[i0:i1]
        self._offset = i0
        self.faults = faults or ReplayFaults()
        self._next = 0          # next sample to deliver (relative to the span)
        self._t0_us: int | None = None
        self.finished = False

    def true_angle(self):
        r = self.recording
        off = int(round(self._offset / self.fs * r.angle_fs))
        return r.angle[off:], r.angle_fs

    def _due_us(self, end_sample: int) -> int:
        """When the block ending at `end_sample` is available (absolute deadline)."""
        t_stream = end_sample / self.fs
        f = self.faults
        if f.stall_at_s is not None and f.stall_at_s <= t_stream < f.stall_at_s + f.stall_s:
            t_stream = f.stall_at_s + f.stall_s      # held back until the stall ends
        if math.isinf(self.speed):
            return self._t0_us
        return self._t0_us + int(round(t_stream / self.speed * 1e6))

    def read(self, timeout_s: float = 1.0) -> SampleBlock | None:
        n = self._emg.shape[0]
        if self._next >= n:
            self.finished = True
            return None
        if self._t0_us is None:
            self._t0_us = host_us()
        end = min(n, self._next + self.block)
        due = self._due_us(end)
        limit = host_us() + int(timeout_s * 1e6)
        if due > limit:
            sleep_until_us(limit)
            return None
        sleep_until_us(due)
        t_arr = host_us()
        x = np.array(self._emg[self._next:end], dtype=np.float32)
        f = self.faults
        if f.nan_at_s is not None:
            a = int(round(f.nan_at_s * self.fs)) - self._next
            b = int(round((f.nan_at_s + f.nan_s) * self.fs)) - self._next
            a, b = max(a, 0), min(b, x.shape[0])
            if a < b:
                x[a:b, 0] = np.nan
        blk = SampleBlock(x, self._next, t_arr)
        self._next = end
        return blk
