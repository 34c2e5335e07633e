"""Device-side stamps from the simulator's target log (`gaitcast-sim ... --target-log CSV`:
seq, t_emg_us, t_rx_us, t_apply_us per accepted target, device clock = host CLOCK_MONOTONIC mod
2^32), merged into the session's rows.

UART targets carry seq and t_emg_us, so they match exactly. MIT-mode CAN frames carry neither: the
simulator numbers the command frames it receives, so CAN rows are matched in time order, each to
the first unused device record received after the frame was written and within `max_wire_ms`.
"""
from __future__ import annotations

import csv
from pathlib import Path

from gaitcast.clock import unwrap32


def read_target_log(path) -> list[dict]:
    p = Path(path)
    if not p.is_file():
        return []
    out = []
    with open(p, newline="") as fh:
        for r in csv.DictReader(fh):
            try:
                out.append({k: (int(v) if v not in ("", None) else None) for k, v in r.items()})
            except (TypeError, ValueError):
                continue   # a line cut short by a crash
    return out


def merge_device_log(rows: list[dict], records: list[dict], by_seq: bool, max_wire_ms: float = 20.0) -> int:
    """Fill t_rx_us (where missing) and t_apply_us of sent rows in place (rows carry the t_emg_us
    they sent as `_t_emg`). Returns the number of rows matched."""
    sent = sorted((r for r in rows if r.get("t_written_us") is not None), key=lambda r: r["t_written_us"])
    matched = 0
    if by_seq:
        index = {(r["seq"], r["t_emg_us"]): r for r in records if r.get("t_emg_us") is not None}
        for row in sent:
            rec = index.get((row.get("seq"), row.get("_t_emg")))
            if rec is None:
                continue
            matched += _fill(row, rec)
        return matched
    recs = [r for r in records if r.get("t_rx_us") is not None]
    j = 0
    for row in sent:
        w = int(row["t_written_us"])
        while j < len(recs):
            rx = unwrap32(recs[j]["t_rx_us"], w)
            if rx < w:
                j += 1
                continue
            if rx - w <= max_wire_ms * 1000:
                matched += _fill(row, recs[j])
                j += 1
            break
    return matched


def _fill(row: dict, rec: dict) -> int:
    w = int(row["t_written_us"])
    if row.get("t_rx_us") is None and rec.get("t_rx_us") is not None:
        row["t_rx_us"] = unwrap32(rec["t_rx_us"], w)
    if rec.get("t_apply_us") is not None:
        row["t_apply_us"] = unwrap32(rec["t_apply_us"], w)
    return 1
