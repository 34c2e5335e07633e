"""What the page shows at one moment, as one JSON-ready dict: built the same way live (the rows
read so far) and in replay (the rows up to the slider's time), so both look alike.

Times on the page are seconds of the host's CLOCK_MONOTONIC since the session's first row or sEMG
block (`t0_us`); the prediction is drawn at the time it is for (its window's end + the horizon),
so its curve runs one horizon ahead of "now".
"""
from __future__ import annotations

import math

import numpy as np

from gaitcast.link.protocol import FAULT_NAMES, STATE_NAMES
from gaitcast.online.latency import STAGE_NAMES, Summary, stage_ms

SPAN_S = 10.0          # seconds of history the plots show
# Runtime flag bits (docs/bundle.md "Flags and bad samples"; tests check them against the runtime's).
FLAG_BITS = {"CLAMPED": 1, "RATE_LIMITED": 2, "NONFINITE_OUTPUT": 4, "HELD": 8, "NONFINITE_INPUT": 16,
             "FLAT": 32, "SATURATED": 64, "GAP": 128}
EVENTS_SHOWN = 12
ROW_KEYS = ("t_reply_us", "t_written_us", "t_ready_us", "t_arrival_us")


def row_time(num: dict, i: int) -> float:
    """When row i was known to the session: the last stamp it has."""
    for k in ROW_KEYS:
        v = num[k][i]
        if v == v:
            return v
    return math.nan


def _n(v, nd=3):
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _names(value, table) -> list[str]:
    if value is None or not math.isfinite(value):
        return []
    return [name for bit, name in table.items() if int(value) & bit]


def _detail(e: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in e.items() if k not in ("kind", "t_us", "state"))


def t0_of(follower, emg) -> float | None:
    cands = []
    if len(follower.rows):
        a = follower.rows.num["t_arrival_us"][0]
        if a == a:
            cands.append(a)
    if emg is not None and len(emg):
        cands.append(emg.t_us[0])
    return min(cands) if cands else None


def build(follower, emg, mode: str, n_rows: int | None = None, t_us: float | None = None,
          t0_us: float | None = None) -> dict:
    """The page's state after the first `n_rows` rows (live: all) at host time `t_us` (live: the
    latest stamp seen)."""
    rows, meta = follower.rows, follower.meta
    n = len(rows) if n_rows is None else n_rows
    t0 = t0_us if t0_us is not None else t0_of(follower, emg)
    period_ms = float(meta.get("period_ms", 50.0))
    horizon_ms = float(meta.get("horizon_ms", 50.0))
    speed = float(meta.get("speed", 1.0) or 1.0)
    out = {
        "mode": mode, "session": "/".join(follower.folder.resolve().parts[-2:]),
        "meta": {k: meta.get(k) for k in ("source", "sink", "bundle", "command", "recording", "channels")},
        "horizon_ms": horizon_ms, "period_ms": period_ms, "speed": speed,
        "rows": n, "started": t0 is not None,
        "ended": bool(follower.ended and n == len(rows) and mode == "live"),
        "end_reason": (meta.get("summary") or {}).get("end_reason") if follower.ended else None,
    }
    # rows of the last SPAN_S: in live logs rows are in the order they finished, close to time order
    per_s = 1000.0 / period_ms
    lo = max(0, n - int(SPAN_S * per_s * 1.5) - 10)
    tail = rows.tail(lo, n)
    if t_us is None:
        cands = [row_time(rows.num, n - 1)] if n else []
        if emg is not None and len(emg):
            cands.append(emg.t_us[-1])
        cands = [c for c in cands if c == c]
        t_us = max(cands) if cands else (t0 or 0.0)
    out["t_s"] = _n((t_us - t0) / 1e6, 3) if t0 is not None else None
    out["counts"] = rows.totals(n)
    out["latest"] = _latest(tail, t0)
    out["latency"] = _latency(tail, t_us)
    out["series"] = _series(tail, t0, t_us, horizon_ms) if t0 is not None else None
    out["device"] = _device(tail)
    upto = t_us if mode == "replay" else math.inf     # live: everything read so far
    out["policy"], out["link_errors"], out["status_counters"] = _status(follower.status, upto)
    ev = [e for e in follower.events if e.get("t_us", 0) <= upto]
    out["events_total"] = len(ev)
    out["holds"] = sum(1 for e in ev if e.get("kind") == "hold")
    out["events"] = [{"t_s": _n((e["t_us"] - t0) / 1e6, 2) if t0 is not None else None,
                      "kind": e.get("kind"), "detail": _detail(e)} for e in ev[-EVENTS_SHOWN:]][::-1]
    if out["policy"] is None and ev:
        out["policy"] = ev[-1].get("state")
    if emg is not None:
        nb = emg.upto(t_us) if mode == "replay" else None
        out["emg"] = {"channels": list((meta.get("emg_log") or {}).get("channels") or meta.get("channels") or []),
                      "units": (meta.get("emg_log") or {}).get("units") or "",
                      **emg.view(t_us, SPAN_S, t0 if t0 is not None else 0.0, nb)}
    else:
        out["emg"] = None
    return out


def _latest(tail: dict, t0) -> dict | None:
    act = tail["action"]
    idx = np.flatnonzero(np.isfinite(tail["seq"]))
    i = int(idx[-1]) if idx.size else (act.size - 1 if act.size else None)
    if i is None:
        return None
    g = {k: tail[k][i] for k in tail if k != "action"}
    st = stage_ms({k: tail[k][i:i + 1] for k in tail if k.startswith("t_") or k == "compute_us"})
    return {
        "seq": None if not math.isfinite(g["seq"]) else int(g["seq"]),
        "t_s": _n((g["t_arrival_us"] - t0) / 1e6, 3) if t0 is not None else None,
        "action": str(act[i]), "angle_deg": _n(g["angle_deg"], 2), "measured_deg": _n(g["measured_deg"], 2),
        "true_deg": _n(g["true_deg"], 2), "phase_start": _n(g["phase_start"], 3),
        "phase_end": _n(g["phase_end"], 3), "pattern": _n(g["pattern"], 3),
        "mu": _n(g["mu"], 3), "sigma": _n(g["sigma"], 3),
        "flags": _names(g["flags"], {b: n for n, b in FLAG_BITS.items()}),
        "device_state": STATE_NAMES.get(int(g["device_state"]), str(g["device_state"]))
        if math.isfinite(g["device_state"]) else None,
        "device_faults": _names(g["device_faults"], FAULT_NAMES),
        "total_ms": _n(st["total"][0], 3),
        "stages_ms": {k: _n(v[0], 3) for k, v in st.items()},
    }


def _latency(tail: dict, t_us: float) -> dict:
    sent = tail["action"] == "sent"
    keep = sent & (tail["t_arrival_us"] >= t_us - SPAN_S * 1e6)
    st = stage_ms({k: tail[k][keep] for k in tail if k.startswith("t_") or k == "compute_us"})
    out = {}
    for name in STAGE_NAMES:
        s = Summary.of(st[name])
        out[name] = {"n": s.n, "p50": _n(s.p50), "p99": _n(s.p99), "max": _n(s.max)}
    return {"window_s": SPAN_S, "stages": out}


def _series(tail: dict, t0: float, t_us: float, horizon_ms: float) -> dict:
    keep = tail["t_arrival_us"] >= t_us - SPAN_S * 1e6 - horizon_ms * 1e3
    order = np.argsort(tail["t_arrival_us"][keep], kind="stable")

    def col(name):
        return tail[name][keep][order]

    def secs(v):
        return [_n((x - t0) / 1e6, 3) for x in v]

    sent = col("action") == "sent"
    t_for = col("t_arrival_us") + horizon_ms * 1e3        # the time each prediction is for
    t_meas = np.where(np.isfinite(col("t_rx_us")), col("t_rx_us"), col("t_reply_us"))
    m_ok = np.isfinite(t_meas) & np.isfinite(col("measured_deg"))
    mo = np.argsort(t_meas[m_ok], kind="stable")
    st = stage_ms({k: col(k) for k in tail if k.startswith("t_") or k == "compute_us"})
    return {
        "t_for_s": secs(t_for), "predicted_deg": [_n(v, 2) for v in col("angle_deg")],
        "sent": [bool(v) for v in sent], "true_deg": [_n(v, 2) for v in col("true_deg")],
        "t_meas_s": secs(t_meas[m_ok][mo]), "measured_deg": [_n(v, 2) for v in col("measured_deg")[m_ok][mo]],
        "t_s": secs(col("t_arrival_us")), "phase_start": [_n(v) for v in col("phase_start")],
        "phase_end": [_n(v) for v in col("phase_end")], "total_ms": [_n(v) for v in st["total"]],
        "action": [str(a) for a in col("action")],
        "t_now_s": _n((t_us - t0) / 1e6, 3),
    }


def _device(tail: dict) -> dict:
    idx = np.flatnonzero(np.isfinite(tail["device_state"]))
    if not idx.size:
        return {"state": None, "faults": [], "measured_deg": None}
    i = int(idx[-1])
    return {"state": STATE_NAMES.get(int(tail["device_state"][i]), str(tail["device_state"][i])),
            "faults": _names(tail["device_faults"][i], FAULT_NAMES),
            "measured_deg": _n(tail["measured_deg"][i], 2)}


def _status(status: list, t_us: float):
    last = None
    for s in reversed(status):
        if s.get("t_us", 0) <= t_us:
            last = s
            break
    if last is None:
        return None, {}, {}
    counters = {k: v for k, v in last.items() if k not in ("t_us", "state", "link_errors")}
    return last.get("state"), dict(last.get("link_errors") or {}), counters
