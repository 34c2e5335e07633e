"""Follow a session folder as another process writes it: session.csv rows, session.json, the side
logs of live_log.py. Only reads files: nothing here can make the session wait.

A file may not exist yet (the session has not started), may end in a half-written line or record
(kept until the rest arrives), and may be replaced (session.csv is rewritten atomically at the end
with the device's apply times; a new inode means: read it again from the start).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from gaitcast.online.live_log import EMG_HEADER, EMG_NAME, EVENTS_NAME, STATUS_NAME
from gaitcast.online.session_log import COLUMNS, CSV_NAME, META_NAME, TEXT_COLUMNS

NUMERIC = tuple(c for c in COLUMNS if c not in TEXT_COLUMNS)


class GrowingFile:
    """The bytes appended to one file since the last read; `reset` tells the caller the file was
    replaced or truncated and everything it held must be read again."""

    def __init__(self, path: Path):
        self.path = path
        self._ino = None
        self._pos = 0
        self.reset = False

    def read_new(self, limit: int = 1 << 24) -> bytes:
        self.reset = False
        try:
            st = os.stat(self.path)
        except OSError:
            return b""
        if st.st_ino != self._ino or st.st_size < self._pos:
            self.reset = self._ino is not None
            self._ino, self._pos = st.st_ino, 0
        if st.st_size <= self._pos:
            return b""
        try:
            with open(self.path, "rb") as fh:
                if os.fstat(fh.fileno()).st_ino != self._ino:
                    return b""                 # replaced between stat and open: next poll
                fh.seek(self._pos)
                data = fh.read(min(limit, st.st_size - self._pos))
        except OSError:
            return b""
        self._pos += len(data)
        return data


class LineFile(GrowingFile):
    """Complete lines only; a partial last line waits for its end."""

    def __init__(self, path: Path):
        super().__init__(path)
        self._rest = b""

    def lines(self) -> list[str]:
        data = self.read_new()
        if self.reset:
            self._rest = b""
        data = self._rest + data
        *done, self._rest = data.split(b"\n")
        return [ln.decode("utf-8", "replace") for ln in done if ln.strip()]


class Rows:
    """session.csv as columns that grow: floats (NaN for empty cells) and the action strings."""

    def __init__(self):
        self.clear()

    def clear(self) -> None:
        self.num = {c: [] for c in NUMERIC}
        self.action: list[str] = []
        self.period_us = 50_000.0
        # Running totals after each row: sent, held, stale, safe, missed deadlines, telemetry.
        self.cum: list[tuple[int, ...]] = []

    def __len__(self) -> int:
        return len(self.action)

    def add_csv_line(self, line: str) -> bool:
        cells = line.rstrip("\r").split(",")
        if len(cells) != len(COLUMNS):
            return False
        vals = {}
        for name, cell in zip(COLUMNS, cells):
            if name in TEXT_COLUMNS:
                continue
            try:
                vals[name] = float(cell) if cell else math.nan
            except ValueError:
                return False
        self._append(vals, cells[COLUMNS.index("action")])
        return True

    def reorder(self, order) -> None:
        """Put the rows in `order` (a replay sorts a log whose rows are not in time order)."""
        rows = [({c: self.num[c][i] for c in NUMERIC}, self.action[i]) for i in order]
        period = self.period_us
        self.clear()
        self.period_us = period
        for vals, action in rows:
            self._append(vals, action)

    def _append(self, vals: dict, action: str) -> None:
        for name, v in vals.items():
            self.num[name].append(v)
        self.action.append(action)
        s, h, st, sf, m, t = self.cum[-1] if self.cum else (0, 0, 0, 0, 0, 0)
        w = vals["t_written_us"]
        # a missed deadline as latency.missed_deadlines counts it: late, unsent or stale
        late = action in ("sent", "stale") and not (w - vals["t_arrival_us"] <= self.period_us)
        self.cum.append((s + (action == "sent"), h + (action == "held"), st + (action == "stale"),
                         sf + (action == "safe"), m + late,
                         t + (math.isfinite(vals["t_rx_us"]) or math.isfinite(vals["t_reply_us"]))))

    def totals(self, n: int | None = None) -> dict:
        n = len(self) if n is None else n
        keys = ("sent", "held", "stale", "safe", "missed", "telemetry")
        return dict(zip(keys, self.cum[n - 1] if n > 0 else (0,) * 6))

    def tail(self, lo: int, n: int) -> dict[str, np.ndarray]:
        """Rows lo..n-1 as arrays, `action` as an object array."""
        out = {c: np.asarray(v[lo:n], dtype=float) for c, v in self.num.items()}
        out["action"] = np.asarray(self.action[lo:n], dtype=object)
        return out



class SessionFollower:
    """Everything a viewer needs from a session folder, read incrementally by `poll()`."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.meta: dict = {}
        self._meta_mtime = None
        self.rows = Rows()
        self.rows_changed = 0          # bumps whenever rows were re-read from the start
        self.events: list[dict] = []
        self.status: list[dict] = []
        self._csv = LineFile(self.folder / CSV_NAME)
        self._events = LineFile(self.folder / EVENTS_NAME)
        self._status = LineFile(self.folder / STATUS_NAME)
        self._emg = GrowingFile(self.folder / EMG_NAME)
        self._emg_rest = b""
        self._header_seen = False
        self.emg_sink = None            # called with (start_index, t_arrival_us, samples) per block

    @property
    def ended(self) -> bool:
        return self.meta.get("summary") is not None

    def poll(self) -> None:
        self._poll_meta()
        lines = self._csv.lines()
        if self._csv.reset:
            self.rows.clear()
            self.rows_changed += 1
            self._header_seen = False
        for ln in lines:
            if not self._header_seen:
                self._header_seen = True
                if ln.startswith("seq,"):
                    continue
            self.rows.add_csv_line(ln)
        lines = self._events.lines()
        if self._events.reset:
            self.events = []
        for ln in lines:
            obj = _json(ln)
            if obj is not None:
                self.events.append(obj)
        lines = self._status.lines()
        if self._status.reset:
            self.status = []
        for ln in lines:
            obj = _json(ln)
            if obj is not None:
                self.status.append(obj)
        self._poll_emg()

    def _poll_meta(self) -> None:
        p = self.folder / META_NAME
        try:
            m = os.stat(p).st_mtime_ns
        except OSError:
            return
        if m == self._meta_mtime:
            return
        try:
            meta = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            return                     # mid-replace: next poll
        self.meta, self._meta_mtime = meta, m
        self.rows.period_us = float(meta.get("period_ms", 50.0)) * 1000.0
        if not self.events and meta.get("events") and not (self.folder / EVENTS_NAME).exists():
            self.events = list(meta["events"])   # a log without events.jsonl (older, or gaitcast-rt)

    def _poll_emg(self) -> None:
        desc = self.meta.get("emg_log")
        data = self._emg.read_new()
        if self._emg.reset:
            self._emg_rest = b""
        if not desc or self.emg_sink is None:
            return
        buf = self._emg_rest + data
        c = len(desc.get("channels", []))
        pos, h = 0, EMG_HEADER.size
        while len(buf) - pos >= h:
            start, t_us, n = EMG_HEADER.unpack_from(buf, pos)
            size = h + 4 * n * c
            if n < 0 or len(buf) - pos < size:
                break
            x = np.frombuffer(buf, dtype="<f4", count=n * c, offset=pos + h).reshape(n, c)
            self.emg_sink(start, t_us, x)
            pos += size
        self._emg_rest = buf[pos:]


def _json(line: str):
    try:
        obj = json.loads(line)
    except json.JSONDecodeError:
        return None
    return obj if isinstance(obj, dict) else None
