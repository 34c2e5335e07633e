"""`gaitcast run --bundle B --source ... --sink ...`: the online job."""
from __future__ import annotations

import sys
import time

from gaitcast.apps.online_run import run_online
from gaitcast.link import parse_link_options
from gaitcast.online.report import write_report
from gaitcast.online.steal_attribution import steal_note
from gaitcast.view.cli_args import add_view_option
from gaitcast.view.launch import start_view
from gaitcast.online.bus_summary import bus_line


def register(sub) -> None:
    p = sub.add_parser("run", help="run a bundle online: sEMG source -> runtime loop -> exoskeleton",
                       description="Stream sEMG from a source through the bundle's C++ runtime loop "
                                   "(one prediction per stride, on a fixed period) and send every "
                                   "target over the link; log predictions, telemetry and latencies. "
                                   "Ctrl-C or SIGTERM: DISABLE, flush the log, print the summary.")
    p.add_argument("--bundle", required=True, help="model bundle folder (gaitcast export)")
    p.add_argument("--source", required=True,
                   help="replay:PATH[?recording=SUBJECT/TRIAL&speed=F&start=S&duration=S&stall=AT:DUR"
                        "&nan=AT:DUR] or lsl:NAME[?timeout=S]")
    p.add_argument("--sink", default="none",
                   help="uart:PORT[@BAUD], can:slcan:PORT, can:socketcan:CHANNEL, can:virtual or none")
    p.add_argument("--duration", type=float, help="stop after S seconds of data")
    p.add_argument("--log", help="session log folder (default runs/session-<time>)")
    p.add_argument("--device-log", help="the simulator's --target-log CSV: adds device apply times")
    p.add_argument("--report", action="store_true", help="also write report.md and figures into the log")
    p.add_argument("--lsl-config", help="your own lsl_api.cfg instead of the loopback-only one")
    p.add_argument("--link-option", action="append", default=[], metavar="KEY=VALUE",
                   help="option for the link (e.g. profile=cubemars_v3, motor_id=2)")
    p.add_argument("--zero", metavar="FILE",
                   help="CAN: the zero file of gaitcast zero (offset_rad, gear ratio, motor id, profile)")
    p.add_argument("--margin-ms", type=float, default=5.0,
                   help="watchdog slack: how late a stride's last block may arrive before the loop "
                        "runs that cycle without it (default 5 ms; the loop wakes on the block "
                        "itself, so the margin adds no latency)")
    p.add_argument("--no-realtime", action="store_true", help="do not ask for SCHED_FIFO")
    p.add_argument("--keep-cpus-awake", action="store_true",
                   help="a SCHED_IDLE busy loop on every CPU during the session, so a virtual machine's idle "
                        "vCPUs never halt (waking them is the host's, uncounted as steal; docs/online.md)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    add_view_option(p, optional_port=False, what="watch the session live")
    p.set_defaults(func=run)


def print_summary(s: dict, out=sys.stdout) -> None:
    def f(v, nd=2):
        return "n/a" if v is None or v != v else f"{v:.{nd}f}"

    print(f"session: {s['targets_sent']} targets sent, {s['telemetry_received']} telemetry, "
          f"{s['targets_held']} held, {s['stale']} stale ({s.get('end_reason', '')})", file=out)
    print(f"  end-to-end latency (arrival -> {s['e2e_ends_at']}): p50 {f(s['e2e_p50_ms'], 3)} ms, "
          f"p99 {f(s['e2e_p99_ms'], 3)} ms, max {f(s['e2e_max_ms'], 3)} ms", file=out)
    print(f"  lead time (horizon {s['horizon_ms']:g} ms - latency): p50 {f(s['lead_time_ms'])} ms, "
          f"worst {f(s['lead_time_min_ms'])} ms", file=out)
    print(f"  missed deadlines {s['missed_deadlines']}{steal_note(s)}, send jitter |p99| "
          f"{f(s['send_jitter_ms']['p99'], 3)} ms", file=out)
    st = s.get("stages_ms") or {}
    parts = [f"{k} {f(v.get('p50'))}/{f(v.get('p99'))}" for k, v in st.items()
             if k != "total" and v.get("n")]
    if parts:
        print("  stages p50/p99 ms: " + ", ".join(parts), file=out)
    lp = s.get("loop") or {}
    if lp:
        rt = (f"SCHED_FIFO {lp.get('policy_priority')}" if lp.get("realtime")
              else f"not real-time ({lp.get('realtime_note', '')})")
        cpu = f" on CPU {lp['cpu']}" if lp.get("cpu", -1) >= 0 else ""
        print(f"  loop: {rt}{cpu}; {lp.get('cycles', 0)} cycles ({lp.get('data_wakeups', 0)} woken by "
              f"data, {lp.get('late_data', 0)} by the watchdog: data late), {lp.get('overruns', 0)} "
              f"overruns", file=out)
    c = s["counters"]
    if "host_steal_ms" in c:
        loop_cpu = f", {c['loop_cpu_steal_ms']:g} ms of it on the loop's CPU" if "loop_cpu_steal_ms" in c else ""
        print(f"  hypervisor steal during the session: {c['host_steal_ms']:g} ms{loop_cpu}", file=out)

    if (line := bus_line(s)) is not None:
        print(line, file=out)
    ev = {k[6:]: v for k, v in s["counters"].items() if k.startswith("event_")}
    if ev:
        print("  events: " + ", ".join(f"{k} {v}" for k, v in sorted(ev.items())), file=out)
    src = s.get("source") or {}
    if "capture_to_arrival_ms" in src:       # gaitcast-rt prints the same line
        d, tc = src["capture_to_arrival_ms"], src.get("time_correction_ms") or {}
        print(f"  LSL {src['library_version']}: capture -> arrival p50 {f(d['p50'], 3)} ms, p99 "
              f"{f(d['p99'], 3)} ms, max {f(d['max'], 3)} ms (time correction {f(tc.get('last'), 3)} ms)",
              file=out)


def run(args) -> int:
    log = args.log or time.strftime("runs/session-%Y%m%d-%H%M%S")
    view = None
    if args.view is not None:      # first: a port in use is an error before anything starts
        view = start_view(log, args.view, args.view_public, print_fn=lambda m: print(m, flush=True))
    try:
        return _run(args, log)
    finally:
        if view is not None:
            view.stop()


def _run(args, log: str) -> int:
    s = run_online(args.bundle, args.source, args.sink, log, duration_s=args.duration, margin_ms=args.margin_ms,
                   device_log=args.device_log, lsl_config=args.lsl_config,
                   link_options=parse_link_options(args.link_option), zero_file=args.zero,
                   realtime=not args.no_realtime, keep_cpus_awake=args.keep_cpus_awake,
                   progress=None if args.quiet else (lambda line: print(line, flush=True)),
                   meta={"command": " ".join(sys.argv)})
    print_summary(s)
    if args.report:
        write_report(log)
        print(f"report: {log}/report.md")
    return 0
