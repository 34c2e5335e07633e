"""Per-miss attribution of missed deadlines to hypervisor steal.

A sampler in a process of its own (steal_child.py: SCHED_OTHER, off the loop's CPU, so it never
holds the session's GIL) reads /proc/stat's steal counters every `period_s` (20 ms) during a
session: a pread of one kept-open descriptor and a parse of the cpu lines. At the end every
missed deadline gets the steal counted on the loop's CPU and on all CPUs between the last sample before its interval began
and the first sample `slack_s` after it ended (a stolen CPU accounts its steal only once it runs
again, at its next tick, and /proc/stat counts in 10 ms units: steal shorter than that can go
unseen, and the bracket can take in steal up to one sample period either side). A gap between
samples longer than the period by 20 ms or more marks a stall: the sampler's CPU (the reader's,
the telemetry thread's and the simulator's) was unavailable to a SCHED_FIFO task, which steal
accounting does not always count (a vCPU held in the host on a page fault; non-preemptible
kernel work, this kernel runs `preempt=none`).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from gaitcast.online.latency import missed_deadlines


class StealSampler:
    """Samples (host time µs, steal of all CPUs, steal of `cpu`) from `path` in a process of its
    own (steal_child.py), writing to `out_file`. `cpu` None or < 0: the all-CPU line only."""

    def __init__(self, out_file, cpu: int | None = None, period_s: float = 0.02, path: str = "/proc/stat",
                 process_cpus: set[int] | None = None, fifo_priority: int = 1):
        self.cpu = cpu if cpu is not None and cpu >= 0 else None
        self.period_s, self.path, self.process_cpus = float(period_s), path, process_cpus
        self.out_file = Path(out_file)
        self.hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self.fifo_priority = int(fifo_priority)
        self.policy = ""
        self.error = ""
        self.cpu_ns = self.start_cpu_ns = None
        self._proc = None
        self._rows = None

    def start(self) -> "StealSampler":
        if not os.access(self.path, os.R_OK):
            self.error = f"cannot read {self.path}"
            return self
        self.out_file.parent.mkdir(parents=True, exist_ok=True)
        self.out_file.write_text("")
        cmd = [sys.executable, "-S", str(Path(__file__).with_name("steal_child.py")), self.path,
               repr(self.period_s), "-" if self.cpu is None else str(self.cpu), str(self.out_file),
               ",".join(str(c) for c in sorted(self.process_cpus or ())), str(self.fifo_priority)]
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE)
        except OSError as exc:
            self.error = f"cannot start the steal sampler: {exc}"
            return self
        self._wait_first_sample()
        return self

    def _wait_first_sample(self, timeout_s: float = 5.0) -> None:
        """Return once the child has written its first sample (or exited), so the session's first
        deadlines are covered: on a loaded machine a fresh interpreter can take a second to start."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self._proc.poll() is None:
            try:
                text = self.out_file.read_bytes()
            except OSError:
                text = b""
            if any(ln and not ln.startswith(b"#") for ln in text.split(b"\n")):
                return
            time.sleep(0.005)

    def stop(self) -> None:
        p, self._proc = self._proc, None
        if p is None:
            return
        p.send_signal(signal.SIGTERM)
        try:
            _, err = p.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
        if p.returncode not in (0, None):
            self.error = f"steal sampler exited {p.returncode}: {err.decode(errors='replace')[-300:]}"

    def _parse(self) -> list[tuple[int, int, int]]:
        if self._rows is None:
            rows = []
            text = self.out_file.read_text() if self.out_file.is_file() else ""
            for ln in text.splitlines():
                if ln.startswith("# cpu_ns "):
                    self.cpu_ns = int(ln.split()[2])
                elif ln.startswith("# policy "):
                    self.policy = ln[len("# policy "):].strip()
                elif ln.startswith("# start_cpu_ns "):
                    self.start_cpu_ns = int(ln.split()[2])
                elif ln.startswith("# error"):
                    self.error = f"{self.path}: {ln[2:]}"
                elif ln.strip():
                    t, a, b = ln.split()
                    rows.append((int(t), int(a), int(b)))
            self._rows = rows
        return self._rows

    def samples(self) -> dict:
        """Recorded samples as arrays: t_us, total_ms, loop_ms (None without a loop CPU)."""
        r = np.asarray(self._parse(), dtype=np.int64).reshape(-1, 3)
        k = 1000.0 / self.hz
        return {"t_us": r[:, 0], "total_ms": r[:, 1] * k, "loop_ms": r[:, 2] * k if self.cpu is not None else None}

    def cost(self) -> dict:
        """The sampler's CPU time: in all, at start-up, and per sample after start-up."""
        n = len(self._parse())
        run_ns = None if self.cpu_ns is None else self.cpu_ns - (self.start_cpu_ns or 0)
        return {"period_ms": self.period_s * 1000, "samples": n, "loop_cpu": self.cpu, "policy": self.policy,
                "cpus": sorted(self.process_cpus) if self.process_cpus else None,
                "cpu_ms": None if self.cpu_ns is None else round(self.cpu_ns / 1e6, 3),
                "startup_cpu_ms": None if self.start_cpu_ns is None else round(self.start_cpu_ns / 1e6, 3),
                "cpu_us_per_sample": round(run_ns / 1e3 / n, 2) if n and run_ns else None,
                "max_gap_ms": round(float(np.max(np.diff(self.samples()["t_us"]))) / 1000, 1) if n > 1 else None,
                **({"error": self.error} if self.error else {})}


def session_steal(samples: dict | None) -> dict:
    """Steal over the whole sampled session: `host_steal_ms` (all CPUs) and, where the loop's CPU
    was sampled, `loop_cpu_steal_ms`. Empty with fewer than two samples."""
    t = None if samples is None else samples.get("t_us")
    if t is None or len(t) < 2:
        return {}
    tot, loop = samples["total_ms"], samples.get("loop_ms")
    res = {"host_steal_ms": round(float(tot[-1] - tot[0]), 1)}
    if loop is not None:
        res["loop_cpu_steal_ms"] = round(float(loop[-1] - loop[0]), 1)
    return res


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
        # where the time went: the block's lateness (the reader's CPU, the source) and the hop
        out.append({"kind": "stale" if r.get("action") == "stale" else "late",
                    "sample_index": r.get("sample_index"), "t0_us": t0, "t1_us": t1,
                    "data_late_ms": round((f(r, "t_arrival_us") - t0) / 1000, 2),
                    "compute_ms": round(f(r, "compute_us") / 1000, 2)})
    left = int(skipped)
    for r in timed:
        if left <= 0:
            break
        run_us = np.nanmax([f(r, "t_written_us"), f(r, "t_ready_us")]) - f(r, "t_handover_us")
        if run_us > period_us + margin_us:
            k = min(left, int((run_us - period_us - margin_us) // period_us) + 1)
            out += [{"kind": "skipped", "sample_index": r.get("sample_index"),
                     "t0_us": f(r, "t_handover_us"), "t1_us": f(r, "t_handover_us") + run_us,
                     "data_late_ms": None, "compute_ms": round(f(r, "compute_us") / 1000, 2)}] * k
            left -= k
    out += [{"kind": "skipped", "sample_index": None, "t0_us": np.nan, "t1_us": np.nan,
             "data_late_ms": None, "compute_ms": None}] * left
    return out


def attribute(misses: list[dict], samples: dict, slack_us: float = 20_000, period_us: float = 20_000,
              stall_ms: float = 20.0) -> list[dict]:
    """Each miss with `loop_cpu_steal_ms` / `host_steal_ms` counted over its bracket of samples
    (None where it has no interval or no sample before it began), `steal` (True: the loop's CPU
    was stolen; all CPUs where the loop's CPU is unknown; None: not known), `sampler_gap_ms` (the
    longest time between two samples in the bracket) and `stall` (that gap exceeded the sampling
    period by `stall_ms` or more: the sampler's CPU was unavailable to it, at SCHED_FIFO 1 a stall
    that steal accounting did not count, e.g. a vCPU held in the host, or non-preemptible kernel
    work)."""
    t = samples.get("t_us")
    t = np.zeros(0, np.int64) if t is None else np.asarray(t)
    tot, loop = samples.get("total_ms"), samples.get("loop_ms")
    out = []
    for m in misses:
        m = dict(m)
        m["loop_cpu_steal_ms"] = m["host_steal_ms"] = m["steal"] = m["sampler_gap_ms"] = m["stall"] = None
        t0, t1 = m["t0_us"], m["t1_us"]
        i = int(np.searchsorted(t, t0, side="right")) - 1 if t.size and t0 == t0 else -1
        if i >= 0:
            j = min(int(np.searchsorted(t, t1 + slack_us, side="left")), t.size - 1)
            m["host_steal_ms"] = round(float(tot[j] - tot[i]), 1)
            if loop is not None:
                m["loop_cpu_steal_ms"] = round(float(loop[j] - loop[i]), 1)
            ref = m["loop_cpu_steal_ms"] if loop is not None else m["host_steal_ms"]
            m["steal"] = bool(ref > 0)
            gap = float(np.max(np.diff(t[i:j + 1]))) / 1000.0 if j > i else 0.0
            m["sampler_gap_ms"] = round(gap, 1)
            m["stall"] = bool(gap - period_us / 1000.0 >= stall_ms)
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
        "missed_deadlines_during_stall": n(lambda m: m.get("stall") is True),
        "missed_deadlines_unexplained": n(lambda m: m["steal"] is False and not m["host_steal_ms"]
                                          and m.get("stall") is False),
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
            f"{s.get('missed_deadlines_during_host_steal', 0)} with steal on any CPU, "
            f"{s.get('missed_deadlines_during_stall', 0)} in a stall of the sampler's CPU; "
            f"{s.get('missed_deadlines_unexplained', 0)} with neither"
            + (f", {unknown} not placed" if unknown else "") + ")")
