"""Side logs a live viewer follows (`gaitcast view`, docs/online.md "The live view").

    emg.bin       every sEMG block as the source delivered it: a record header `<qqi` (start_index,
                  t_arrival_us, n samples) then n x C little-endian float32, channels in
                  session.json's order. Written by the reader thread after the block is pushed to
                  the loop, so the loop never waits for it.
    events.jsonl  one JSON object per session event, appended when it happens (session.json keeps
                  them all too, but is rewritten only at start and close).
    status.jsonl  the policy state and the session's counters, appended by the reader thread 4 times
                  a second (nothing the loop holds: plain reads of Python values).

Each writer owns its file and is used by one thread (events under the session's log lock), so no
lock is added anywhere; data is flushed at most `flush_s` after it was written.
"""
from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import numpy as np

EMG_NAME, EVENTS_NAME, STATUS_NAME = "emg.bin", "events.jsonl", "status.jsonl"
EMG_FORMAT = "gaitcast-emg/1"
EMG_HEADER = struct.Struct("<qqi")     # start_index, t_arrival_us, n samples


class EmgLogWriter:
    def __init__(self, folder, n_channels: int, flush_s: float = 0.05):
        self.path = Path(folder) / EMG_NAME
        self._fh = open(self.path, "wb")
        self.n_channels = int(n_channels)
        self._flush_s, self._last = flush_s, time.monotonic()

    @staticmethod
    def describe(channels, fs_hz: float, units: str) -> dict:
        """What session.json says about emg.bin (the reader needs nothing else)."""
        return {"file": EMG_NAME, "format": EMG_FORMAT, "record": "<qqi then n x C <f4",
                "channels": list(channels), "fs_hz": float(fs_hz), "units": units}

    def block(self, start_index: int, t_arrival_us: int, samples) -> None:
        x = np.ascontiguousarray(samples, dtype="<f4")
        if self._fh.closed or x.ndim != 2 or x.shape[1] != self.n_channels:
            return
        self._fh.write(EMG_HEADER.pack(int(start_index), int(t_arrival_us), x.shape[0]))
        self._fh.write(x.data)
        now = time.monotonic()
        if now - self._last >= self._flush_s:
            self._fh.flush()
            self._last = now

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


class JsonLinesWriter:
    """Appends one JSON object per line and flushes it (events are rare; status is 4 Hz)."""

    def __init__(self, path):
        self.path = Path(path)
        self._fh = open(self.path, "w")

    def write(self, obj: dict) -> None:
        if self._fh.closed:
            return
        self._fh.write(json.dumps(obj, default=_plain, separators=(",", ":")) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def _plain(v):
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    if isinstance(v, np.floating):
        return float(v)
    return str(v)
