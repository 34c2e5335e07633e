"""`gaitcast bench online`: end-to-end latency of a bundle run online against the exoskeleton
simulator on a pseudo-terminal, as `gaitcast demo` runs it (its `SimulatorProcess`: wire-time
emulation at 921600 baud or 1 Mbit/s CAN over slcan, real-time priority where permitted, kept off
the loop's CPU), for issue 8's goals: total p99 <= 5 ms, lead time >= 40 ms, no missed deadline.

Reference, measured in the same process just before the session: the bundle's bare hop (the C++
runtime's own per-hop time, back to back, one stride per call, on the CPU the loop will take).
The ratio total p99 / bare hop p99 says how much the online chain (queue, wake-up, cold caches
after 50 ms of other work, link, device) adds to the compute it cannot do without.
"""
from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from gaitcast.apps.bench._common import add_json_arg, write_json
from gaitcast.apps.simulator import SimOptions, SimulatorProcess
from gaitcast.data.synth import generate
from gaitcast.errors import ConfigError, GaitcastError
from gaitcast.online.keep_awake import KeepAwake
from gaitcast.online.report import json_clean, write_report
from gaitcast.online.session import OnlineSession
from gaitcast.online.sinks import TargetSink
from gaitcast.online.sources import ReplaySource, load_recording
from gaitcast.online.steal_attribution import steal_note
from gaitcast.runtime import Runtime
import numpy as np

GOAL_P99_MS = 5.0
GOAL_LEAD_MS = 40.0
LINKS = ("uart", "can")


def register(sub) -> None:
    p = sub.add_parser("online", help="end-to-end latency online: bundle -> C++ loop -> simulated exoskeleton on a pty")
    p.add_argument("--bundle", required=True, help="model bundle folder (gaitcast export; gaitcast demo writes DIR/bundle)")
    p.add_argument("--link", default="uart", help="uart (921600 baud emulated) or can (slcan, 1 Mbit/s emulated); default uart")
    p.add_argument("--duration", type=float, default=60.0, help="seconds of streaming (default 60)")
    p.add_argument("--data", help="dataset folder to replay (default: a synthetic recording made for the bundle)")
    p.add_argument("--recording", help="SUBJECT/TRIAL in --data (default: its first recording)")
    p.add_argument("--ref-hops", type=int, default=400, help="hops for the bare-hop reference (default 400)")
    p.add_argument("--keep-cpus-awake", action="store_true",
                   help="a SCHED_IDLE busy loop on every CPU during the session, so a VM's idle vCPUs never halt "
                        "(their wake-up is the host's, uncounted as steal; docs/online.md)")
    p.add_argument("--out", help="keep the session log, device logs and report.md here (default: a temporary folder)")
    add_json_arg(p)
    p.set_defaults(func=run)


def _check(args):
    if args.link not in LINKS:
        raise ConfigError(f"--link {args.link!r}: use uart or can")
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigError(f"--duration {args.duration}: give a positive number of seconds, e.g. --duration 60")
    if args.ref_hops < 10:
        raise ConfigError(f"--ref-hops {args.ref_hops}: give at least 10 hops")
    b = Path(args.bundle)
    if not (b / "manifest.json").is_file():
        raise ConfigError(f"--bundle {b}: no manifest.json there; export a bundle with `gaitcast export` "
                          "or use the one `gaitcast demo --quick` writes to DIR/bundle")
    if args.recording and not args.data:
        raise ConfigError("--recording needs --data (the dataset folder that holds it)")
    if args.data and not Path(args.data).exists():
        raise ConfigError(f"--data {args.data}: no such file or folder")


def _recording(rt, args, seconds: float):
    """The replayed recording: --data's, or a synthetic one with the bundle's channels and rate."""
    if args.data:

        return load_recording(args.data, args.recording), "data"

    try:
        ds = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=max(5.0, seconds), seed=7,
                      channels=tuple(rt.channel_names), emg_fs=float(rt.fs))
    except GaitcastError as exc:
        raise ConfigError(f"cannot synthesise a recording for this bundle ({exc}); pass --data DIR "
                          "[--recording SUBJECT/TRIAL] with its channels") from exc
    return ds.recordings[0], "synthetic"


def _reference_hops(bundle, emg, hops: int, cpu) -> dict:
    """The bare hop, back to back on the loop's CPU: p50/p99/max of the runtime's total_ns."""
    rt = Runtime(bundle)
    L, S = int(rt.window_length), int(rt.stride)
    old = None
    if cpu is not None:
        try:
            old = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {cpu})
        except OSError:
            old = None
    try:
        n = emg.shape[0]
        if n < L + 2 * S:
            raise ConfigError(f"the recording has {n} samples, fewer than one window + 2 strides ({L + 2 * S})")
        rt.process(emg[:L + 4 * S])                       # warm-up (first inferences allocate)
        ns, pos = [], L + 4 * S
        while len(ns) < hops:
            if pos + S > n:
                pos = L
            out = rt.process(emg[pos:pos + S])
            ns += [int(v) for v in out["total_ns"]]
            pos += S
    finally:
        if old is not None:
            os.sched_setaffinity(0, old)
    a = np.asarray(ns[:hops], float) / 1e6
    q = {k: float(np.percentile(a, p, method="inverted_cdf")) for k, p in (("p50", 50), ("p99", 99))}
    return {"hops": int(a.size), **q, "max": float(a.max()), "cpu": cpu}


def _machine(label: str) -> dict:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return {f"utc_{label}": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            f"load_avg_{label}": [round(v, 2) for v in load]}


def _session(rt, rec, args, folder: Path) -> tuple[dict, dict, str]:
    sim = SimulatorProcess(folder / "device", SimOptions(link=args.link))   # the demo's simulator
    sink = None
    awake = KeepAwake().start() if args.keep_cpus_awake else None
    try:
        sink = TargetSink(sim.sink_spec, can_log=folder / "session" / "can.log" if args.link == "can" else None)
        session = OnlineSession(rt, ReplaySource(rec, speed=1.0), sink, folder / "session",
                                duration_s=args.duration, device_log=sim.target_log,
                                meta={"command": "gaitcast " + " ".join(sys.argv[1:]), "recording": rec.key,
                                      "keep_cpus_awake": awake.cpus if awake else []})
        s = session.run()
        if awake is not None:
            s["keep_cpus_awake"] = {"cpus": awake.cpus, "running_at_end": awake.running}
    finally:
        if awake is not None:
            awake.stop()
        if sink is not None:
            sink.close()
        device = sim.stop()
    return s, device, sim.realtime


def _fmt(v, nd=3) -> str:
    return "n/a" if v is None or v != v else f"{v:.{nd}f}"


def _report(fig: dict, s: dict, print_fn=print) -> None:
    m = fig["machine"]
    print_fn(f"gaitcast bench online: {fig['bundle']} over {fig['link_desc']}, {fig['duration_s']:g} s of "
             f"{fig['recording']} ({fig['recording_kind']})")
    print_fn(f"machine: {m['utc_start']} -> {m['utc_end']}, load average {' '.join(map(str, m['load_avg_start']))} "
             f"-> {' '.join(map(str, m['load_avg_end']))}, {m['cpus']} CPUs; loop "
             + (f"SCHED_FIFO {m['loop_priority']}" if m["loop_realtime"] else f"not real-time ({m['loop_realtime_note']})")
             + (f" on CPU {m['loop_cpu']}" if m["loop_cpu"] >= 0 else " (not pinned)")
             + f"; simulator {m['simulator_realtime'] or 'SCHED_FIFO 70'}"
             + (f"; SCHED_IDLE spinners on CPUs {m['keep_cpus_awake']}" if m["keep_cpus_awake"] else ""))
    print_fn(f"{'stage':8s} {'n':>6s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}")
    for name, st in s["stages_ms"].items():
        print_fn(f"{name:8s} {st['n']:6d} {_fmt(st['p50']):>8s} {_fmt(st['p99']):>8s} {_fmt(st['max']):>8s}")
    print_fn(f"total ends at {s['e2e_ends_at']}; targets sent {s['targets_sent']}, telemetry {s['telemetry_received']}, "
             f"held {s['targets_held']}, stale {s['stale']} ({s['end_reason']})")
    print_fn(f"lead time (horizon {s['horizon_ms']:g} ms - total): p50 {_fmt(s['lead_time_ms'], 2)} ms, "
             f"at p99 {_fmt(s['lead_time_p99_ms'], 2)} ms, worst {_fmt(s['lead_time_min_ms'], 2)} ms")

    print_fn(f"missed deadlines {s['missed_deadlines']}{steal_note(s)}")
    for m in ((s.get("steal_attribution") or {}).get("misses") or [])[:10]:
        span = None if m.get("t0_us") is None else (m["t1_us"] - m["t0_us"]) / 1000
        print_fn(f"  {m['kind']:7s} sample {m.get('sample_index')}: {_fmt(span, 1)} ms, data late "
                 f"{_fmt(m.get('data_late_ms'), 1)} ms, hop {_fmt(m.get('compute_ms'), 1)} ms; steal "
                 f"{_fmt(m.get('loop_cpu_steal_ms'), 0)} ms on the loop's CPU, {_fmt(m.get('host_steal_ms'), 0)} "
                 f"ms in all; longest sampler gap {_fmt(m.get('sampler_gap_ms'), 1)} ms")
    j = s["send_jitter_ms"]
    print_fn(f"send jitter vs the {s['period_ms']:g} ms grid: |p50| {_fmt(j['p50'])} ms, |p99| {_fmt(j['p99'])} ms, "
             f"max {_fmt(j['max'])} ms")
    c = s["counters"]
    samp = (s.get("steal_attribution") or {}).get("sampler", {})
    print_fn(f"hypervisor steal: {c.get('host_steal_ms', 'n/a')} ms on all CPUs, {c.get('loop_cpu_steal_ms', 'n/a')} ms "
             f"on the loop's CPU; sampler {samp.get('policy') or 'n/a'} on CPUs {samp.get('cpus')}: "
             f"{samp.get('samples', 0)} samples every {samp.get('period_ms', 'n/a')} ms, "
             f"{samp.get('cpu_us_per_sample', 'n/a')} us of CPU each, longest gap {samp.get('max_gap_ms', 'n/a')} ms")
    r = fig["reference"]
    print_fn(f"reference, same process, just before: bare hop ({r['hops']} back to back on CPU {r['cpu']}) "
             f"p50 {_fmt(r['p50'])} ms, p99 {_fmt(r['p99'])} ms, max {_fmt(r['max'])} ms")
    print_fn(f"ratio: total p99 / bare hop p99 = {_fmt(fig['ratio_total_p99_to_hop_p99'], 2)}; "
             f"online compute p99 / bare hop p99 = {_fmt(fig['ratio_compute_p99_to_hop_p99'], 2)}")
    for text, ok in fig["goals"].items():
        print_fn(f"goal {text}: {'met' if ok else 'NOT met'}")


def run(args) -> int:
    _check(args)
    rt = Runtime(args.bundle)
    # A margin past the duration: the window before the first target and the session's start.
    rec, kind = _recording(rt, args, args.duration + rt.window_length / rt.fs + 3.0)
    if rec.duration_s < args.duration:
        print(f"note: {rec.key} lasts {rec.duration_s:.1f} s, less than --duration {args.duration:g}: "
              "the session ends with it", flush=True)
    try:
        loop_cpu = max(os.sched_getaffinity(0)) if len(os.sched_getaffinity(0)) >= 2 else None
    except (AttributeError, OSError):
        loop_cpu = None
    ref = _reference_hops(args.bundle, rec.emg, args.ref_hops, loop_cpu)
    tmp = None if args.out else tempfile.mkdtemp(prefix="gaitcast-bench-online-")
    folder = Path(args.out or tmp)
    for old in ("session", "device"):          # a rerun must not mix in an earlier run's logs
        if (folder / old).is_dir():
            shutil.rmtree(folder / old)
    try:
        start = _machine("start")
        s, device, sim_rt = _session(rt, rec, args, folder)
        end = _machine("end")
        if args.out:
            write_report(folder / "session")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    lp = s.get("loop") or {}
    total_p99, compute_p99 = s["e2e_p99_ms"], s["stages_ms"]["compute"]["p99"]
    fig = {
        "bundle": str(args.bundle), "link": args.link,
        "link_desc": "UART 921600 baud (emulated) on a pty" if args.link == "uart" else "CAN slcan 1 Mbit/s (emulated) on a pty",
        "duration_s": args.duration, "recording": rec.key, "recording_kind": kind,
        "machine": {**start, **end, "cpus": os.cpu_count(), "loop_cpu": int(lp.get("cpu", -1)),
                    "loop_realtime": bool(lp.get("realtime")), "loop_priority": lp.get("policy_priority"),
                    "loop_realtime_note": lp.get("realtime_note", ""), "threads": s.get("threads", {}),
                    "simulator_realtime": sim_rt,
                    "keep_cpus_awake": (s.get("keep_cpus_awake") or {}).get("cpus", [])},
        "reference": ref,
        "ratio_total_p99_to_hop_p99": total_p99 / ref["p99"] if ref["p99"] > 0 else math.nan,
        "ratio_compute_p99_to_hop_p99": compute_p99 / ref["p99"] if ref["p99"] > 0 else math.nan,
        "goals": {f"total p99 <= {GOAL_P99_MS:g} ms": bool(total_p99 <= GOAL_P99_MS),
                  f"lead time at p99 >= {GOAL_LEAD_MS:g} ms": bool(s["lead_time_p99_ms"] >= GOAL_LEAD_MS),
                  f"no missed deadline in {args.duration:g} s": s["missed_deadlines"] == 0},
        "device": {k: v for k, v in device.items() if isinstance(v, (int, float, str, bool))},
        **({"out": str(folder)} if args.out else {}),
        "session": s,
    }
    _report(fig, s)
    if args.out:
        print(f"session log, device logs and report.md: {folder}")
    write_json(args.json, json_clean(fig))
    return 0
