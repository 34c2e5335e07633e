"""The session log: one folder per online session.

    session.csv   one row per target: the prediction, its timestamps, the true angle where the
                  source knows it, and the device's telemetry for it
    session.json  what ran (bundle, source, sink, horizon, period), events (faults, stalls,
                  reconnects, with host times) and the closing summary
    can.log       CAN traffic in candump format, written by the CAN link when the sink is CAN
    events.jsonl, status.jsonl, emg.bin   side logs for a live viewer (live_log.py)

Rows are appended as targets go out and flushed at least once a second, so a session killed
mid-way still leaves a readable log; session.json is rewritten at start and at close.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaitcast.online.errors import SessionLogError
from gaitcast.online.live_log import EVENTS_NAME, JsonLinesWriter

FORMAT = "gaitcast-session/1"
CSV_NAME, META_NAME, CAN_LOG_NAME = "session.csv", "session.json", "can.log"

# Column order of session.csv. Integers are µs of the host's CLOCK_MONOTONIC unless noted.
COLUMNS = (
    "seq",              # link sequence number (empty when the sink sent nothing)
    "sample_index",     # index of the window's last sample in the source stream
    "t_stream_s",       # that sample's time in the stream (s)
    "angle_deg",        # target sent (after the runtime's safety stage)
    "pattern", "mu", "sigma", "phase_start", "phase_end",
    "flags",            # runtime flags (bad samples, held, clamped, ...)
    "compute_us",       # runtime's own compute time for this prediction
    "true_deg",         # recorded angle at t_stream_s + horizon (replay sources only)
    "t_arrival_us", "t_handover_us", "t_ready_us", "t_written_us", "t_rx_us", "t_apply_us",
    "t_reply_us",       # host read the device's answer
    "measured_deg", "measured_vel_dps", "torque_nm", "device_state", "device_faults",
    "action",           # sent | stale (older than a period: dropped) | held (source stalled:
                        # last safe target repeated) | safe (device not active: nothing sent)
)
INT_COLUMNS = {"seq", "sample_index", "flags", "compute_us", "t_arrival_us", "t_handover_us",
               "t_ready_us", "t_written_us", "t_rx_us", "t_apply_us", "t_reply_us", "device_state",
               "device_faults"}
TEXT_COLUMNS = {"action"}


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return "" if not math.isfinite(f) else repr(round(f, 6))
    if isinstance(v, (np.integer, np.bool_)):
        return str(v.item())
    return str(v)


class SessionLogWriter:
    """Appends target rows to DIR/session.csv; `close(summary)` writes the final session.json."""

    def __init__(self, folder, meta: dict, flush_s: float = 1.0):
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SessionLogError(f"cannot create the session log folder {self.folder}: {exc}; "
                                  "pass a writable --log DIR") from exc
        self.meta = {"format": FORMAT, **meta, "events": [], "summary": None}
        self._fh = open(self.folder / CSV_NAME, "w", newline="")
        self._csv = csv.writer(self._fh)
        self._csv.writerow(COLUMNS)
        self._flush_s, self._last_flush = flush_s, time.monotonic()
        self.rows_written = 0
        self._write_meta()
        self._events = JsonLinesWriter(self.folder / EVENTS_NAME)
        self.closed = False

    @property
    def can_log_path(self) -> Path:
        return self.folder / CAN_LOG_NAME

    def row(self, **values) -> None:
        unknown = set(values) - set(COLUMNS)
        if unknown:
            raise SessionLogError(f"unknown session log column(s) {sorted(unknown)}")
        self._csv.writerow([_cell(values.get(c)) for c in COLUMNS])
        self.rows_written += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self._fh.flush()
            self._last_flush = now

    def rewrite(self, rows) -> None:
        """Replace session.csv with `rows` (dicts of COLUMNS), atomically: used once at the end to
        add the device's apply times, which arrive in the device's own log."""
        if not self.closed:
            self._fh.close()
        tmp = self.folder / (CSV_NAME + ".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow([_cell(r.get(c)) for c in COLUMNS])
        tmp.replace(self.folder / CSV_NAME)
        self._fh = open(self.folder / CSV_NAME, "a", newline="")
        self._csv = csv.writer(self._fh)
        self.rows_written = len(rows)

    def event(self, kind: str, t_us: int, **detail) -> None:
        """A fault, stall or policy action, kept in session.json in time order."""
        e = {"kind": kind, "t_us": int(t_us), **detail}
        self.meta["events"].append(e)
        self._events.write(e)

    def flush(self) -> None:
        if not self.closed:
            self._fh.flush()
            self._write_meta()

    def close(self, summary: dict | None = None) -> None:
        if self.closed:
            return
        self.meta["summary"] = summary
        self._fh.flush()
        self._fh.close()
        self._events.close()
        self._write_meta()
        self.closed = True

    def _write_meta(self) -> None:
        tmp = self.folder / (META_NAME + ".tmp")
        tmp.write_text(json.dumps(self.meta, indent=2, default=_json_default) + "\n")
        tmp.replace(self.folder / META_NAME)


def _json_default(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


@dataclass
class SessionLog:
    """A session log read back: `columns` maps each CSV column to an array (float with NaN for
    empty numeric cells; object for text), `meta` is session.json."""

    folder: Path
    columns: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["seq"])

    @property
    def horizon_ms(self) -> float:
        return float(self.meta.get("horizon_ms", 50.0))

    @property
    def period_ms(self) -> float:
        return float(self.meta.get("period_ms", 50.0))


def load_session(folder) -> SessionLog:
    """Read a session folder (or its session.csv). Errors name the file and what is wrong."""
    path = Path(folder)
    if path.is_file() and path.name == CSV_NAME:
        path = path.parent
    csv_path, meta_path = path / CSV_NAME, path / META_NAME
    if not csv_path.is_file():
        raise SessionLogError(f"{csv_path} not found: pass the folder that `gaitcast run --log DIR` "
                              "or `gaitcast demo` wrote (it holds session.csv and session.json)")
    meta = {}
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise SessionLogError(f"{meta_path} is not valid JSON ({exc}); the session was probably "
                                  "killed while writing it; delete it to read the CSV alone") from exc
        if meta.get("format") != FORMAT:
            raise SessionLogError(f"{meta_path} has format {meta.get('format')!r}, expected {FORMAT!r}")
    with open(csv_path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(header) != COLUMNS:
            raise SessionLogError(f"{csv_path}: header does not match {FORMAT} (got {header}); it was "
                                  "written by another tool or version")
        raw = [r for r in reader if r]
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(COLUMNS):
        cells = []
        for i, r in enumerate(raw):
            if len(r) != len(COLUMNS):
                raise SessionLogError(f"{csv_path} line {i + 2}: {len(r)} fields, expected "
                                      f"{len(COLUMNS)}; the file is truncated or edited")
            cells.append(r[j])
        if name in TEXT_COLUMNS:
            cols[name] = np.array(cells, dtype=object)
        else:
            try:
                cols[name] = np.array([float(c) if c != "" else np.nan for c in cells],
                                      dtype=np.float64)
            except ValueError as exc:
                raise SessionLogError(f"{csv_path}: column {name!r} holds a non-number ({exc})") from exc
    return SessionLog(path, cols, meta)
