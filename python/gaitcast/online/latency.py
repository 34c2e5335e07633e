"""Per-target latency bookkeeping and its statistics.

Every target carries host-clock timestamps (µs, CLOCK_MONOTONIC) taken where it passes a stage:

    arrival   the block holding the window's last sample reached the host (source read returned)
    handover  that block was handed to the runtime
    ready     the runtime returned the prediction
    written   the SET_TARGET frame was written to the link
    rx        the device received it (TELEMETRY t_rx_us, unwrapped)
    apply     the device controller applied it (simulator's apply log; optional)
    reply     the host read the device's answer (TELEMETRY, or the CAN reply)

Stages are the differences between consecutive stamps (see `stage_ms`). The prediction is for `horizon_ms` after the window's end, so the
lead time - how far ahead of the real knee the target reaches the actuator - is horizon - total.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STAMPS = ("arrival", "handover", "ready", "written", "rx", "apply", "reply")
STAGES = (  # name, from, to (consecutive stamps; "wait" and "compute" split handover -> ready)
    ("queue", "arrival", "handover"),
    ("wait", "handover", "ready"),
    ("compute", None, None),
    ("send", "ready", "written"),
    ("wire", "written", "rx"),
    ("device", "rx", "apply"),
)
STAGE_NAMES = tuple(s[0] for s in STAGES) + ("total",)


def _col(rows, name, n):
    v = np.asarray(rows.get(name, []), dtype=np.float64)
    return v if v.size == n else np.full(n, np.nan)


def stage_ms(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Stage durations in ms from the stamp columns `t_<stamp>_us` and `compute_us` (NaN where a
    stamp is missing). `wait` is the time a block sat in the loop's queue until its cycle, i.e.
    handover -> ready minus the runtime's own compute time. `total` runs from arrival to apply;
    without apply times to device receive; without those (CAN has no device clock) to the host
    reading the reply, an upper bound."""
    n = max((np.asarray(rows.get(f"t_{s}_us", [])).size for s in STAMPS), default=0)
    t = {s: _col(rows, f"t_{s}_us", n) for s in STAMPS}
    compute = _col(rows, "compute_us", n)
    out = {}
    for name, a, b in STAGES:
        if name == "compute":
            out[name] = compute / 1000.0
        elif name == "wait":
            out[name] = (t[b] - t[a] - np.nan_to_num(compute)) / 1000.0
        else:
            out[name] = (t[b] - t[a]) / 1000.0
    end = np.where(np.isfinite(t["apply"]), t["apply"], np.where(np.isfinite(t["rx"]), t["rx"], t["reply"]))
    out["total"] = (end - t["arrival"]) / 1000.0
    return out


def total_ends_at(rows) -> str:
    """Which stamp the total latency ends at: apply, rx or reply."""
    for s in ("apply", "rx", "reply"):
        if np.isfinite(np.asarray(rows.get(f"t_{s}_us", []), dtype=np.float64)).any():
            return s
    return "none"


@dataclass(frozen=True)
class Summary:
    """p50/p99/max/mean and count of one series (ms); NaN when it has no finite value."""

    n: int
    p50: float
    p99: float
    max: float
    mean: float

    @classmethod
    def of(cls, values) -> "Summary":
        v = np.asarray(values, dtype=np.float64)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        # inverted_cdf: the smallest observed value with at least q of the samples at or below it.
        return cls(int(v.size), float(np.percentile(v, 50, method="inverted_cdf")),
                   float(np.percentile(v, 99, method="inverted_cdf")), float(v.max()), float(v.mean()))

    def as_dict(self) -> dict:
        return {"n": self.n, "p50": self.p50, "p99": self.p99, "max": self.max, "mean": self.mean}


def send_jitter_ms(t_written_us, period_ms: float) -> np.ndarray:
    """Offset (ms) of each send time from the nearest point of a grid of `period_ms` anchored at
    the first send. A steady loop gives values near 0; a late cycle shows as +, an early one as -."""
    t = np.asarray(t_written_us, dtype=np.float64)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return np.zeros(0)
    rel = (t - t[0]) / 1000.0
    return rel - np.round(rel / period_ms) * period_ms


def missed_deadlines(t_arrival_us, t_written_us, period_ms: float) -> np.ndarray:
    """True for each target not written within one period of its window's last sample arriving
    (the next window's data would be there before this target left), or never written."""
    a = np.asarray(t_arrival_us, dtype=np.float64)
    w = np.asarray(t_written_us, dtype=np.float64)
    late = (w - a) > period_ms * 1000.0
    return late | ~np.isfinite(w)


def latency_summary(rows: dict[str, np.ndarray], horizon_ms: float, period_ms: float,
                    skipped_boundaries: int = 0) -> dict:
    """The numbers the report and summary.json show: per-stage and total p50/p99/max, lead time
    (horizon minus total; its p50 and the worst case, from the total's p99 and max), missed
    deadlines (late or unsent targets plus stride boundaries the loop skipped) and send jitter."""
    rows = dict(rows)
    action = rows.get("action")
    if action is not None and len(action):
        # Deadlines and latency concern the targets the loop produced: those sent, and those
        # dropped as stale; holds and safe-state rows are the fault policy's, reported apart.
        action = np.asarray(action, dtype=object)
        timed = (action == "sent") | (action == "stale")
        missed = missed_deadlines(np.asarray(rows["t_arrival_us"], float)[timed],
                                  np.asarray(rows["t_written_us"], float)[timed], period_ms)
        sent = action == "sent"
        rows = {k: (np.asarray(v)[sent] if np.asarray(v).size == action.size else v) for k, v in rows.items()}
    else:
        missed = missed_deadlines(rows.get("t_arrival_us", []), rows.get("t_written_us", []), period_ms)
    st = stage_ms(rows)
    stages = {k: Summary.of(v).as_dict() for k, v in st.items()}
    total = stages["total"]
    jitter = send_jitter_ms(rows.get("t_written_us", []), period_ms)
    return {
        "stages_ms": stages,
        "e2e_p50_ms": total["p50"], "e2e_p99_ms": total["p99"], "e2e_max_ms": total["max"],
        "e2e_ends_at": total_ends_at(rows),
        "lead_time_ms": horizon_ms - total["p50"] if total["n"] else math.nan,
        "lead_time_p99_ms": horizon_ms - total["p99"] if total["n"] else math.nan,
        "lead_time_min_ms": horizon_ms - total["max"] if total["n"] else math.nan,
        "missed_deadlines": int(missed.sum()) + int(skipped_boundaries),
        "send_jitter_ms": {**Summary.of(np.abs(jitter)).as_dict(),
                           "std": float(np.std(jitter)) if jitter.size else math.nan},
        "horizon_ms": horizon_ms, "period_ms": period_ms,
    }
