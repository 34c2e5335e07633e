"""Per-target latency bookkeeping and its statistics.

Every target carries host-clock timestamps (µs, CLOCK_MONOTONIC) taken where it passes a stage:

    arrival   the block holding the window's last sample reached the host (source read returned)
    handover  that block was handed to the runtime
    ready     the runtime returned the prediction
    written   the SET_TARGET frame was written to the link
    rx        the device received it (TELEMETRY t_rx_us, unwrapped)
    apply     the device controller applied it (simulator's apply log; optional)

Stages are the differences between consecutive stamps; `total` runs from arrival to apply (to rx
when no apply time is known). The prediction is for `horizon_ms` after the window's end, so the
lead time - how far ahead of the real knee the target reaches the actuator - is horizon - total.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STAMPS = ("arrival", "handover", "ready", "written", "rx", "apply")
STAGES = (
    ("queue", "arrival", "handover"),
    ("compute", "handover", "ready"),
    ("send", "ready", "written"),
    ("wire", "written", "rx"),
    ("device", "rx", "apply"),
)


def stage_ms(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Stage durations in ms from stamp columns `t_<stamp>_us` (NaN where a stamp is missing),
    plus `total` (arrival -> apply, or -> rx where apply is unknown)."""
    t = {s: np.asarray(rows.get(f"t_{s}_us", []), dtype=np.float64) for s in STAMPS}
    n = max((v.size for v in t.values()), default=0)
    t = {s: (v if v.size == n else np.full(n, np.nan)) for s, v in t.items()}
    out = {name: (t[b] - t[a]) / 1000.0 for name, a, b in STAGES}
    end = np.where(np.isfinite(t["apply"]), t["apply"], t["rx"])
    out["total"] = (end - t["arrival"]) / 1000.0
    return out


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
    st = stage_ms(rows)
    stages = {k: Summary.of(v).as_dict() for k, v in st.items()}
    total = stages["total"]
    jitter = send_jitter_ms(rows.get("t_written_us", []), period_ms)
    missed = missed_deadlines(rows.get("t_arrival_us", []), rows.get("t_written_us", []), period_ms)
    return {
        "stages_ms": stages,
        "e2e_p50_ms": total["p50"], "e2e_p99_ms": total["p99"], "e2e_max_ms": total["max"],
        "e2e_includes_apply": bool(np.isfinite(np.asarray(rows.get("t_apply_us", []),
                                                          dtype=np.float64)).any()),
        "lead_time_ms": horizon_ms - total["p50"] if total["n"] else math.nan,
        "lead_time_p99_ms": horizon_ms - total["p99"] if total["n"] else math.nan,
        "lead_time_min_ms": horizon_ms - total["max"] if total["n"] else math.nan,
        "missed_deadlines": int(missed.sum()) + int(skipped_boundaries),
        "send_jitter_ms": {**Summary.of(np.abs(jitter)).as_dict(),
                           "std": float(np.std(jitter)) if jitter.size else math.nan},
        "horizon_ms": horizon_ms, "period_ms": period_ms,
    }
