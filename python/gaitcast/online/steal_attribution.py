"""Per-miss attribution of missed deadlines to hypervisor steal.

A sampler thread (SCHED_OTHER, off the loop's CPU) reads /proc/stat's steal counters every
`period_s` (20 ms) during a session: a pread of one kept-open descriptor and a parse of the first
lines, about 5 µs of CPU and no lock the loop takes. At the end every missed deadline gets the
steal counted on the loop's CPU and on all CPUs between the last sample before its interval began
and the first sample `slack_s` after it ended (a stolen CPU accounts its steal only once it runs
again, at its next tick, and /proc/stat counts in 10 ms units: steal shorter than that can go
unseen, and the bracket can take in steal up to one sample period either side).
"""
from __future__ import annotations

import os
import threading
import time

import numpy as np

from gaitcast.online.latency import missed_deadlines

_FIELD_STEAL = 8   # "cpuN user nice system idle iowait irq softirq steal ..." (proc(5))


class StealSampler:
    """Samples (host time µs, steal of all CPUs, steal of `cpu`) from `path` on its own thread.
    `cpu` None or < 0: the all-CPU line only. Nothing is recorded where the file has no steal."""

    def __init__(self, cpu: int | None = None, period_s: float = 0.02, path: str = "/proc/stat",
                 thread_cpus: set[int] | None = None, clock=None):
        from gaitcast.online.clock import now_us

        self.cpu = cpu if cpu is not None and cpu >= 0 else None
        self.period_s, self.path, self.thread_cpus = float(period_s), path, thread_cpus
        self._clock = clock or now_us
        self._keys = (b"cpu",) + ((f"cpu{self.cpu}".encode(),) if self.cpu is not None else ())
        self.t_us: list[int] = []
        self.total: list[int] = []
        self.loop: list[int] = []
        self.cpu_ns = 0           # the sampler thread's own CPU time
        self.error = ""
        self._stop = threading.Event()
        self._thread = None
        try:
            self._fd = os.open(path, os.O_RDONLY)
        except OSError as exc:
            self._fd = None
            self.error = f"cannot read {path}: {exc.strerror}"
        self.hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

    def sample(self) -> bool:
        """Take one sample now; False (and `error` set) where the file has no steal figures."""
        if self._fd is None:
            return False
        t = self._clock()
        try:
            head = os.pread(self._fd, 8192, 0).split(b"\n", (self.cpu or 0) + 2)
        except OSError as exc:
            self.error = f"cannot read {self.path}: {exc.strerror}"
            return False
        vals = {}
        for ln in head:
            parts = ln.split(None, _FIELD_STEAL + 1)
            if parts and parts[0] in self._keys and len(parts) > _FIELD_STEAL:
                vals[parts[0]] = int(parts[_FIELD_STEAL])
        if len(vals) < len(self._keys):
            self.error = f"{self.path} has no steal figure for {[k.decode() for k in self._keys]}"
            return False
        self.t_us.append(t)
        self.total.append(vals[b"cpu"])
        self.loop.append(vals[self._keys[-1]])
        return True

    def _run(self) -> None:
        # Threads inherit the creator's policy: this one must never compete with the loop.
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            if self.thread_cpus:
                os.sched_setaffinity(0, self.thread_cpus)
        except (AttributeError, OSError):
            pass
        c0 = time.thread_time_ns()
        next_t = time.monotonic()
        while not self._stop.is_set():
            if not self.sample():
                break
            next_t += self.period_s
            self._stop.wait(max(0.0, next_t - time.monotonic()))
        self.cpu_ns = time.thread_time_ns() - c0

    def start(self) -> "StealSampler":
        if self._fd is not None:
            self._thread = threading.Thread(target=self._run, name="gaitcast-steal", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(2.0)
            self._thread = None
        if self._fd is not None:
            if not self.error:
                self.sample()      # the closing sample brackets misses near the end
            os.close(self._fd)
            self._fd = None

    def samples(self) -> dict:
        """Recorded samples as arrays: t_us, total_ms, loop_ms (None without a loop CPU)."""
        k = 1000.0 / self.hz
        return {"t_us": np.asarray(self.t_us, np.int64), "total_ms": np.asarray(self.total, float) * k,
                "loop_ms": np.asarray(self.loop, float) * k if self.cpu is not None else None}

    def cost(self) -> dict:
        n = len(self.t_us)
        return {"period_ms": self.period_s * 1000, "samples": n, "loop_cpu": self.cpu,
                "cpu_ms": round(self.cpu_ns / 1e6, 3),
                "cpu_us_per_sample": round(self.cpu_ns / 1e3 / n, 2) if n else None,
                **({"error": self.error} if self.error else {})}


def miss_intervals(rows: list[dict], period_us: float, margin_us: float, skipped: int) -> list[dict]:
    """Every missed deadline the summary counts, with the host-time interval it belongs to:
    late or unsent targets (sent or stale rows, as `latency_summary` counts them) from when their
    data arrived (or should have) to when they were written (or found stale); and the stride
    boundaries the loop skipped, placed at the cycles that overran (ready more than a period plus
    the watchdog margin after the hand-over) in time order; those the rows cannot place get no
    interval."""
    timed = [r for r in rows if r.get("action") in ("sent", "stale")]

    def f(r, k):
        v = r.get(k)
        return float(v) if v is not None and v == v else np.nan

    arr = np.array([f(r, "t_arrival_us") for r in timed])
    wr = np.array([f(r, "t_written_us") for r in timed])
    out = []
    for r, late in zip(timed, missed_deadlines(arr, wr, period_us / 1000.0) if timed else []):
        if not late:
            continue
        t0 = np.nanmin([f(r, "t_arrival_us"), f(r, "_t_data_us")])
        t1 = np.nanmax([f(r, "t_written_us"), f(r, "t_ready_us"), t0 + period_us])
        out.append({"kind": "stale" if r.get("action") == "stale" else "late",
                    "sample_index": r.get("sample_index"), "t0_us": t0, "t1_us": t1})
    left = int(skipped)
    for r in timed:
        if left <= 0:
            break
        run_us = np.nanmax([f(r, "t_written_us"), f(r, "t_ready_us")]) - f(r, "t_handover_us")
        if run_us > period_us + margin_us:
            k = min(left, int((run_us - period_us - margin_us) // period_us) + 1)
            out += [{"kind": "skipped", "sample_index": r.get("sample_index"),
                     "t0_us": f(r, "t_handover_us"), "t1_us": f(r, "t_handover_us") + run_us}] * k
            left -= k
    out += [{"kind": "skipped", "sample_index": None, "t0_us": np.nan, "t1_us": np.nan}] * left
    return out


def attribute(misses: list[dict], samples: dict, slack_us: float = 20_000) -> list[dict]:
    """Each miss with `loop_cpu_steal_ms` / `host_steal_ms` counted over its bracket of samples
    (None where it has no interval or no sample before it began) and `steal` (True: the loop's CPU
    was stolen; all CPUs where the loop's CPU is unknown; None: not known)."""
    t = samples.get("t_us")
    t = np.zeros(0, np.int64) if t is None else np.asarray(t)
    tot, loop = samples.get("total_ms"), samples.get("loop_ms")
    out = []
    for m in misses:
        m = dict(m)
        m["loop_cpu_steal_ms"] = m["host_steal_ms"] = m["steal"] = None
        t0, t1 = m["t0_us"], m["t1_us"]
        i = int(np.searchsorted(t, t0, side="right")) - 1 if t.size and t0 == t0 else -1
        if i >= 0:
            j = min(int(np.searchsorted(t, t1 + slack_us, side="left")), t.size - 1)
            m["host_steal_ms"] = round(float(tot[j] - tot[i]), 1)
            if loop is not None:
                m["loop_cpu_steal_ms"] = round(float(loop[j] - loop[i]), 1)
            ref = m["loop_cpu_steal_ms"] if loop is not None else m["host_steal_ms"]
            m["steal"] = bool(ref > 0)
        out.append(m)
    return out


def attribution_summary(attributed: list[dict], cost: dict, keep: int = 200) -> dict:
    """Summary fields: the counts beside `missed_deadlines` and the per-miss list (first `keep`)."""
    def n(pred):
        return sum(1 for m in attributed if pred(m))

    clean = [{k: (None if isinstance(v, float) and v != v else (int(v) if k in ("t0_us", "t1_us") else v))
              for k, v in m.items()} for m in attributed[:keep]]
    return {
        "missed_deadlines_during_steal": n(lambda m: m["steal"] is True),
        "missed_deadlines_during_host_steal": n(lambda m: (m["host_steal_ms"] or 0) > 0),
        "missed_deadlines_steal_unknown": n(lambda m: m["steal"] is None),
        "steal_attribution": {"sampler": cost, "misses": clean,
                              **({"misses_left_out": len(attributed) - keep} if len(attributed) > keep else {})},
    }


def steal_note(s: dict) -> str:
    """" (k during hypervisor steal ...)" after the missed-deadline count, where attributed."""
    if not s.get("missed_deadlines") or "missed_deadlines_during_steal" not in s:
        return ""
    unknown = s.get("missed_deadlines_steal_unknown", 0)
    return (f" ({s['missed_deadlines_during_steal']} while the hypervisor stole the loop's CPU, "
            f"{s.get('missed_deadlines_during_host_steal', 0)} with steal on any CPU"
            + (f", {unknown} not placed" if unknown else "") + ")")
