"""Hypervisor steal time from /proc/stat: time this (virtual) machine's CPUs were ready to run but
the host ran something else. No scheduling policy inside the guest can win that time back, so a
session reports it beside its missed deadlines: a miss during steal is the host's, not gaitcast's.
"""
from __future__ import annotations

import os

_FIELD_STEAL = 8   # "cpuN user nice system idle iowait irq softirq steal ..." (proc(5))


def read_steal_ms(path: str = "/proc/stat") -> dict[str, float] | None:
    """Cumulative steal per CPU line ("cpu" = all CPUs, "cpu0", ...) in ms; None where the kernel
    does not report it (not Linux, or a kernel without steal accounting)."""
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError:
        return None
    hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    out = {}
    for ln in lines:
        parts = ln.split()
        if not parts or not parts[0].startswith("cpu") or len(parts) <= _FIELD_STEAL:
            continue
        try:
            out[parts[0]] = int(parts[_FIELD_STEAL]) * 1000.0 / hz
        except ValueError:
            continue
    return out or None


def steal_between(before: dict | None, after: dict | None, cpu: int | None = None) -> dict:
    """Steal during an interval: `host_steal_ms` over all CPUs and, for `cpu`, `loop_cpu_steal_ms`
    (the loop's own CPU). Empty where the kernel gave no figures."""
    if not before or not after:
        return {}
    res = {"host_steal_ms": round(after.get("cpu", 0.0) - before.get("cpu", 0.0), 1)}
    key = f"cpu{cpu}" if cpu is not None and cpu >= 0 else None
    if key and key in before and key in after:
        res["loop_cpu_steal_ms"] = round(after[key] - before[key], 1)
    return res
