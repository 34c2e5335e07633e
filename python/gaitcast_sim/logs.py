"""Simulator logs: UART frames with timestamps, the per-target receive/apply log, percentiles."""
from __future__ import annotations

import csv
import math
from pathlib import Path


def percentiles(values: list[float], qs=(50, 99)) -> dict[str, float | None]:
    """Nearest-rank percentiles plus max; None for an empty list."""
    out: dict[str, float | None] = {}
    s = sorted(values)
    for q in qs:
        out[f"p{q}"] = s[max(0, math.ceil(q / 100 * len(s)) - 1)] if s else None
    out["max"] = s[-1] if s else None
    return out


class FrameLog:
    """UART frames as CSV: t_us (device clock), dir (rx/tx), cmd, hex."""

    def __init__(self, path: str | Path) -> None:
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(["t_us", "dir", "cmd", "hex"])

    def write(self, t_us: int, direction: str, cmd: int, frame: bytes) -> None:
        self._w.writerow([t_us, direction, f"0x{cmd:02X}", frame.hex(" ").upper()])

    def close(self) -> None:
        self._f.close()


class TargetLog:
    """Per accepted target: seq, t_emg_us (echoed), t_rx_us (device receive), t_apply_us (first
    controller tick that used it; empty when a newer target superseded it before a tick)."""

    FIELDS = ["seq", "t_emg_us", "t_rx_us", "t_apply_us"]

    def __init__(self, path: str | Path | None = None) -> None:
        self.records: list[dict] = []
        self._pending: dict[int, dict] = {}
        self._f = open(path, "w", newline="") if path else None
        self._w = csv.DictWriter(self._f, self.FIELDS) if self._f else None
        if self._w:
            self._w.writeheader()
            self._f.flush()

    def received(self, seq: int, t_emg_us: int | None, t_rx_us: int) -> None:
        rec = {"seq": seq, "t_emg_us": t_emg_us, "t_rx_us": t_rx_us, "t_apply_us": None}
        for old in self._pending.values():  # superseded before any tick used it
            self._emit(old)
        self._pending = {seq: rec}
        self.records.append(rec)

    def applied(self, seq: int, t_apply_us: int) -> None:
        rec = self._pending.pop(seq, None)
        if rec is not None:
            rec["t_apply_us"] = t_apply_us
            self._emit(rec)

    def _emit(self, rec: dict) -> None:
        if self._w:
            self._w.writerow(rec)
            self._f.flush()

    def close(self) -> None:
        for rec in self._pending.values():
            self._emit(rec)
        self._pending = {}
        if self._f:
            self._f.close()
            self._f = None

    @staticmethod
    def read(path: str | Path) -> list[dict]:
        with open(path, newline="") as f:
            return [{k: (int(v) if v not in ("", None) else None) for k, v in row.items()}
                    for row in csv.DictReader(f)]
