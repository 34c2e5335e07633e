"""Real-time set-up for Python threads and processes: SCHED_FIFO, CPU placement, and giving them back.

The one Python helper (the C++ loop has its own, FixedPeriodLoop::setup_realtime): the session's
reader and telemetry threads, the simulator process and the benchmarks all come here. Linux
scheduling calls with pid 0 act on the calling thread.
"""
from __future__ import annotations

import os
from dataclasses import dataclass


def request_fifo(priority: int, who: str = "this thread", pid: int = 0) -> str:
    """Ask SCHED_FIFO at `priority`; returns "" when granted, else why not (for the log)."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return "not requested"
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
        return ""
    except OSError as exc:
        return (f"SCHED_FIFO refused for {who} ({exc.strerror}); needs CAP_SYS_NICE or an rtprio limit: "
                "expect occasional late cycles under load")


@dataclass
class Saved:
    """A thread's scheduling and affinity before `save()`, for `restore()`."""
    policy: int | None = None
    param: object = None
    affinity: set | None = None


def save() -> Saved:
    s = Saved()
    try:
        s.policy, s.param = os.sched_getscheduler(0), os.sched_getparam(0)
    except (AttributeError, OSError):
        pass
    try:
        s.affinity = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        pass
    return s


def restore(s: Saved) -> None:
    if s.affinity:
        try:
            os.sched_setaffinity(0, s.affinity)
        except OSError:
            pass
    if s.policy is not None:
        try:
            os.sched_setscheduler(0, s.policy, s.param)
        except OSError:
            pass


def split_cpus() -> tuple[int, set[int]] | None:
    """(a CPU for the loop alone, the CPUs for everything else), or None with fewer than two: the
    loop gets the last allowed CPU, so other SCHED_FIFO threads never queue behind its compute."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    if len(allowed) < 2:
        return None
    return allowed[-1], set(allowed[:-1])


def place(cpus: set[int] | None) -> tuple[str | None, dict]:
    """Move this thread onto `cpus` (None: leave it). Returns (an error, or None) and what it got."""
    err = None
    if cpus is not None:
        try:
            os.sched_setaffinity(0, cpus)
        except OSError as exc:
            err = exc.strerror
    got: dict = {}
    try:
        pol = os.sched_getscheduler(0)
        got = {"policy": "SCHED_FIFO" if pol == os.SCHED_FIFO else "SCHED_OTHER",
               "priority": os.sched_getparam(0).sched_priority, "cpus": sorted(os.sched_getaffinity(0))}
    except (AttributeError, OSError):
        pass
    return err, got
