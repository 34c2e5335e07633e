"""`gaitcast bench link`: host-send -> device-receive latency over the UART pty and the slcan pty,
with and without wire-time emulation, against the simulator in its own process.

UART: each TELEMETRY carries the device's receive time t_rx_us on the CLOCK_MONOTONIC both sides
share, so latency = t_rx_us - send time. slcan: MIT replies carry no time, so the simulator's
target log (t_rx_us per command, in order) is matched to the host's send times.
Goal (issue 7): p99 <= 1 ms without emulation on this machine.
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

from gaitcast.apps.bench._common import add_json_arg, write_json
from gaitcast.errors import ConfigError, GaitcastError
from gaitcast.link import wire_us, open_link
from gaitcast_sim.cli import set_realtime
from gaitcast_sim.logs import TargetLog
from gaitcast_sim.simulator import SpawnedSimulator

GOAL_P99_MS = 1.0


def register(sub) -> None:
    p = sub.add_parser("link", help="exoskeleton link latency over UART and slcan pseudo-terminals")
    p.add_argument("--n", type=int, default=400, help="targets per case (default 400)")
    p.add_argument("--period-ms", type=float, default=5.0, help="time between targets (default 5)")
    p.add_argument("--cases", default="uart,uart_wire,slcan,slcan_wire",
                   help="comma-separated subset of uart,uart_wire,slcan,slcan_wire")
    p.add_argument("--realtime", action="store_true",
                   help="run the simulator and the host loop under SCHED_FIFO (if allowed)")
    add_json_arg(p)
    p.set_defaults(func=run)


def _pct(values: list[float]) -> dict[str, float]:
    s = sorted(values)
    def q(p):
        return s[max(0, math.ceil(p / 100 * len(s)) - 1)]
    return {"p50": q(50), "p99": q(99), "max": s[-1]}


def _split_cores() -> tuple[set[int] | None, set[int] | None]:
    try:
        cores = sorted(os.sched_getaffinity(0))
    except AttributeError:
        return None, None
    if len(cores) < 2:
        return None, None
    return {cores[0]}, {cores[1]}


def _case(name: str, n: int, period_s: float, workdir: Path, realtime: bool = False) -> dict:
    link_path, log = str(workdir / f"{name}.pty"), workdir / f"{name}.csv"
    if name.startswith("uart"):
        args = ["uart", "--pty-link", link_path, "--target-log", str(log)]
        spec = f"uart:{link_path}"
    else:
        args = ["can", "--interface", "slcan", "--pty-link", link_path, "--target-log", str(log)]
        spec = f"can:slcan:{link_path}"
    if name.endswith("_wire"):
        args.append("--wire-time" if name.startswith("uart") else "--frame-time")
    if realtime:
        args.append("--realtime")
    host_core, sim_core = _split_cores()
    sim = SpawnedSimulator(args, link_path)
    try:
        if sim_core is not None:  # host and simulator each on their own core
            os.sched_setaffinity(sim.proc.pid, sim_core)
            os.sched_setaffinity(0, host_core)
        with open_link(spec) as link:
            link.enable()
            sends, telemetry = [], []
            next_t = time.monotonic()
            for _ in range(n):
                sends.append(wire_us())
                link.send_target(30.0)
                telemetry += link.poll()
                next_t += period_s
                time.sleep(max(0.0, next_t - time.monotonic()))
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and len(telemetry) < n:
                telemetry += link.poll()
                time.sleep(0.001)
            link.disable()
    except GaitcastError:
        raise
    finally:
        sim.stop()
        if host_core is not None:
            os.sched_setaffinity(0, host_core | sim_core)
    if name.startswith("uart"):
        lat = [t.latency_us / 1000 for t in telemetry if t.latency_us is not None]
    else:
        recs = TargetLog.read(log)
        lat = [((r["t_rx_us"] - s) & 0xFFFFFFFF) / 1000 for r, s in zip(recs, sends)]
    recs = TargetLog.read(log)
    apply = [((r["t_apply_us"] - r["t_rx_us"]) & 0xFFFFFFFF) / 1000 for r in recs
             if r["t_apply_us"] is not None]
    if len(lat) < n * 0.95:
        raise RuntimeError(f"{name}: only {len(lat)} of {n} targets were measured")
    return {"latency_ms": _pct(lat), "apply_ms": _pct(apply) if apply else None, "n": len(lat)}


def run(args) -> int:
    if args.n < 10:
        raise ConfigError(f"--n {args.n}: give at least 10 targets per case")
    if args.period_ms <= 0:
        raise ConfigError(f"--period-ms {args.period_ms} must be positive")
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = set(cases) - {"uart", "uart_wire", "slcan", "slcan_wire"}
    if bad:
        raise ConfigError(f"unknown case(s) {sorted(bad)}: use uart, uart_wire, slcan, slcan_wire")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    figures: dict = {"n": args.n, "period_ms": args.period_ms, "goal_p99_ms": GOAL_P99_MS,
                     "load_avg_1min": load, "cpus": os.cpu_count()}
    print(f"gaitcast bench link: host send -> device receive, {args.n} targets every "
          f"{args.period_ms:g} ms, simulator in its own process (load average {load:.2f} on "
          f"{os.cpu_count()} CPUs: tails grow with other work on the machine)")
    print(f"{'case':12s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}   apply p99 ms")
    figures["realtime"] = False
    if args.realtime:
        msg = set_realtime()
        figures["realtime"] = msg.startswith("real-time")
        print(f"host: {msg}")
    with tempfile.TemporaryDirectory(prefix="gaitcast-bench-link-") as tmp:
        for name in cases:
            r = _case(name, args.n, args.period_ms / 1000, Path(tmp), args.realtime)
            lat = r["latency_ms"]
            ap = r["apply_ms"]["p99"] if r["apply_ms"] else float("nan")
            print(f"{name:12s} {lat['p50']:8.3f} {lat['p99']:8.3f} {lat['max']:8.3f}   {ap:.3f}")
            for k, v in lat.items():
                figures[f"{name}_{k}_ms"] = round(v, 4)
            if r["apply_ms"]:
                figures[f"{name}_apply_p99_ms"] = round(r["apply_ms"]["p99"], 4)
    for key in ("uart", "slcan"):
        if f"{key}_p99_ms" in figures:
            ok = figures[f"{key}_p99_ms"] <= GOAL_P99_MS
            print(f"{key}: p99 {figures[f'{key}_p99_ms']:.3f} ms vs goal {GOAL_P99_MS} ms: "
                  f"{'met' if ok else 'NOT met'}")
    write_json(args.json, figures)
    return 0
