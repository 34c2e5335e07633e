"""The session's summary: latency by stage, counters, the loop's statistics and the steal
attribution of missed deadlines (steal_attribution.py)."""
from __future__ import annotations

import numpy as np

from gaitcast.online.latency import latency_summary
from gaitcast.online.steal_attribution import attribute, attribution_summary, miss_intervals, session_steal

_TIME_COLUMNS = ("t_arrival_us", "t_handover_us", "t_ready_us", "t_written_us", "t_rx_us", "t_apply_us",
                 "t_reply_us", "compute_us")


def row_order(r: dict):
    return r.get("t_ready_us") or r.get("t_written_us") or 0


def steal_samples(sampler, loop_stats: dict) -> dict | None:
    """The steal sampler's recording; None without a sampler."""
    if sampler is None:
        return None
    samples = sampler.samples()
    if samples["loop_ms"] is not None and int(loop_stats.get("cpu", -1)) != sampler.cpu:
        samples["loop_ms"] = None          # the loop was not pinned where planned: all CPUs
    return samples


def summarize(sh, *, loop_stats: dict, sampler, horizon_ms: float, period_ms: float, margin_ms: float,
              threads: dict, end_reason: str) -> dict:
    rows = sorted(sh.rows, key=row_order)
    cols = {k: np.array([r.get(k) if r.get(k) is not None else np.nan for r in rows], dtype=float)
            for k in _TIME_COLUMNS}
    cols["action"] = np.array([r.get("action") for r in rows], dtype=object)
    missed_cycles = int(loop_stats.get("missed_cycles", 0))
    lat = latency_summary(cols, horizon_ms, period_ms, skipped_boundaries=missed_cycles)
    c = sh.counters
    counters = dict(c)
    counters["skipped_boundaries"] = missed_cycles
    counters.update({f"runtime_{k}": v for k, v in sh.runtime.counters().items()
                     if not isinstance(v, (list, tuple))})
    try:
        counters.update({f"link_{k}": v for k, v in sh.sink.stats().items() if isinstance(v, (int, float))})
    except Exception:
        pass
    samples = steal_samples(sampler, loop_stats)
    counters.update(session_steal(samples))
    steal = {}
    if samples is not None:
        misses = miss_intervals(rows, sh.period_us, margin_ms * 1000.0, missed_cycles)
        steal = attribution_summary(attribute(misses, samples, period_us=sampler.period_s * 1e6), sampler.cost())
    return {
        **lat, **steal, "end_reason": end_reason,
        "targets_sent": int(c["targets_sent"]),
        "targets_held": int(c["targets_held"]),
        "telemetry_received": int(c["telemetry_received"]),
        "stale": int(c["stale"]),
        "not_sent_safe": int(c["not_sent_safe"]),
        "loop": {**{k: v for k, v in loop_stats.items() if isinstance(v, (int, float, str, bool))},
                 **{f"{k}_ms": {q: loop_stats[k][f"{q}_ns"] / 1e6 for q in ("p50", "p99", "max")}
                    for k in ("gil_wait", "wake_late", "output") if k in loop_stats}},
        "threads": dict(threads),
        "counters": counters,
    }


def progress_line(sh, now: int, t_first) -> str:
    el = (now - t_first) / 1e6 if t_first else 0.0
    c = sh.counters
    return (f"  {el:6.1f} s  state {str(sh.state):6s} targets {c['targets_sent']:5d}  telemetry "
            f"{c['telemetry_received']:5d}  stale {c['stale']}  events "
            f"{sum(v for k, v in c.items() if k.startswith('event_'))}")
