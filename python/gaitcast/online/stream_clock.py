"""Stream time against host time: when a block's data should have arrived, and the recorded angle
at a stream time (for the session's accuracy columns)."""
from __future__ import annotations

import collections

import numpy as np


class StreamAnchor:
    """When a block's last sample should have arrived: the sliding minimum (over the last
    `window_s`) of arrival minus stream time, plus its stream time. Blocks can arrive late, never
    early, so the minimum tracks the source's schedule (and a clock drift, within the window)
    while a burst after a stall is recognised as old data.

    Stream time is the sample count over the rate or, where the source stamps its samples (LSL:
    `t_capture_us`), the capture time: then a stream that stops and comes back with fresh samples
    is on time at once, where a count would call them as late as the gap was long for the
    window's 10 s. gaitcast-rt's `Session::data_time` is the same rule."""

    def __init__(self, fs: float, speed: float, window_s: float = 10.0):
        self.fs, self.speed, self.window_s = float(fs), float(speed), float(window_s)
        self._offsets = collections.deque()   # (t_arrival_us, offset_us), a monotonic deque

    def data_time(self, end_index: int, t_arrival_us: int, t_capture_us: int | None = None) -> int:
        stream_us = float(t_capture_us) if t_capture_us else end_index / self.fs / self.speed * 1e6
        off = t_arrival_us - stream_us
        q = self._offsets
        while q and q[-1][1] >= off:
            q.pop()                       # the front holds the window's minimum
        q.append((t_arrival_us, off))
        while q[0][0] < t_arrival_us - self.window_s * 1e6:
            q.popleft()
        return int(q[0][1] + stream_us)


class TrueAngle:
    """The source's recorded angle (if it has one), linearly interpolated at a stream time."""

    def __init__(self, truth):
        self._truth = None if truth is None else (np.asarray(truth[0], float), float(truth[1]))

    def at(self, t_s: float) -> float | None:
        if self._truth is None:
            return None
        a, fs = self._truth
        i = t_s * fs
        if not (0 <= i <= a.size - 1):
            return None
        j = int(i)
        f = i - j
        return float(a[j] if f == 0 or j + 1 >= a.size else a[j] * (1 - f) + a[j + 1] * f)
