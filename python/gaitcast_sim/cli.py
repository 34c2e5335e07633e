"""`gaitcast-sim` / `python -m gaitcast_sim`: the knee exoskeleton simulator on UART or CAN.

    gaitcast-sim uart --pty-link /tmp/exo [--wire-time] [--baud 921600] [faults] [logs]
    gaitcast-sim can --interface slcan --pty-link /tmp/exo-can [--profile legacy] [--motor AK80-9]
    gaitcast-sim can --interface socketcan --channel can0

Runs until SIGINT/SIGTERM or --duration, then prints a summary (JSON with --summary-json).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys

from gaitcast.realtime import request_fifo
from gaitcast_sim.faults import FaultError, Faults, parse_silence, parse_temp_rise, parse_window
from gaitcast_sim.simulator import Simulator


def _faults_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("fault injection (host -> device path)")
    g.add_argument("--drop-rate", type=float, default=0.0, help="probability a frame is lost")
    g.add_argument("--corrupt-rate", type=float, default=0.0,
                   help="probability each byte gets a bit flipped (CAN: the frame is lost)")
    g.add_argument("--duplicate-rate", type=float, default=0.0, help="probability a frame arrives twice")
    g.add_argument("--latency-ms", type=float, default=0.0, help="extra delay before the device sees a frame")
    g.add_argument("--jitter-ms", type=float, default=0.0, help="uniform extra delay 0..J ms")
    g.add_argument("--silence", action="append", default=[], metavar="START_S:DURATION_S",
                   help="the device hears and answers nothing for a while (repeatable)")
    g.add_argument("--disconnect-after", type=float, metavar="S", help="close the link after S s")
    g.add_argument("--temp-rise", metavar="AT_S:DEGREES", help="heat the joint by DEGREES at AT_S")
    g.add_argument("--error-burst", action="append", default=[], metavar="START_S:DURATION_S",
                   help="CAN: the bus is error-passive for a while (slcan F flags; error frames on "
                        "virtual/socketcan)")
    g.add_argument("--bus-off", action="append", default=[], metavar="START_S:DURATION_S",
                   help="CAN: bus-off for DURATION_S (inf: never comes back); slcan stays bus-off "
                        "until the host closes and re-opens the adapter")
    g.add_argument("--seed", type=int, default=0, help="random seed of the fault injector")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pty-link", metavar="PATH",
                   help="make PATH a symlink to the pseudo-terminal the host opens")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--start-angle", type=float, default=10.0, help="initial knee angle, degrees")
    p.add_argument("--joint-min", type=float, default=0.0, help="knee hard stop, degrees")
    p.add_argument("--joint-max", type=float, default=120.0, help="knee hard stop, degrees")
    p.add_argument("--target-log", metavar="CSV", help="per target: seq, t_emg_us, t_rx_us, t_apply_us")
    p.add_argument("--status", action="store_true", help="show a live status line on stderr")
    p.add_argument("--realtime", action="store_true",
                   help="run the loop under SCHED_FIFO (as firmware runs in interrupts), if allowed")
    p.add_argument("--summary-json", metavar="FILE", help="also write the exit summary as JSON")
    _faults_args(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gaitcast-sim", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="link", metavar="LINK", required=True)
    u = sub.add_parser("uart", help="protocol v1 over a pseudo-terminal or a serial port")
    u.add_argument("--port", help="use this existing serial port instead of a pseudo-terminal")
    u.add_argument("--baud", type=int, default=921600, help="baud rate (8N1) for --wire-time/--port")
    u.add_argument("--wire-time", action="store_true", help="emulate the bytes' time on the wire")
    u.add_argument("--frame-log", metavar="CSV", help="log every UART frame with its time")
    _common(u)
    c = sub.add_parser("can", help="an AK-series actuator in MIT mode behind a CAN interface")
    c.add_argument("--interface", choices=("slcan", "virtual", "socketcan"), default="slcan")
    c.add_argument("--channel", default="gaitcast", help="virtual/socketcan channel (e.g. can0)")
    c.add_argument("--profile", choices=("legacy", "cubemars_v3"), default="legacy")
    c.add_argument("--motor", default="AK80-9", help="motor model whose MIT ranges apply")
    c.add_argument("--motor-id", type=int, default=1)
    c.add_argument("--gear-ratio", type=float, default=1.0, help="motor rad per knee rad")
    c.add_argument("--offset", type=float, default=0.0, help="motor position at knee 0 deg, rad")
    c.add_argument("--motor-timeout-ms", type=float, default=100.0,
                   help="no command for this long: zero torque")
    c.add_argument("--frame-time", action="store_true", help="emulate 1 Mbit/s frame times")
    c.add_argument("--not-mit-mode", action="store_true",
                   help="fault: the motor is in another control mode and ignores MIT frames")
    c.add_argument("--candump-log", metavar="LOG", help="log CAN traffic as candump .log")
    _common(c)
    return parser


def set_realtime(priority: int = 10) -> str:
    """SCHED_FIFO for this process: the loop sleeps in select() every millisecond, so it cannot
    starve the machine. Returns what happened, for the log."""
    note = request_fifo(priority, "the simulator")
    return f"real-time scheduling SCHED_FIFO priority {priority}" if not note else \
        f"real-time scheduling not allowed ({note}); running at normal priority"


def _ms(p: dict) -> str:
    if not p or p.get("p50") is None:
        return "n/a"
    return f"p50 {p['p50']:.3f} / p99 {p['p99']:.3f} / max {p['max']:.3f} ms"


def format_summary(s: dict) -> str:
    lines = [f"gaitcast-sim summary ({s['link']} on {s['path']})"]
    if s["link"] == "uart":
        lines += [
            f"  frames received {s['rx_ok']}, CRC errors {s['rx_crc_errors']}, frame errors "
            f"{s['rx_frame_errors']}, garbage bytes {s['rx_garbage_bytes']}",
            f"  targets accepted {s['targets_accepted']}, NACKs {s['nacks_sent']} "
            f"{s['nack_reasons'] or ''}, watchdog trips {s['watchdog_trips']}",
            f"  t_emg -> t_rx  {_ms(s['t_emg_to_rx_ms'])}",
            f"  t_rx -> apply  {_ms(s['rx_to_apply_ms'])}",
            f"  final state {('IDLE', 'ACTIVE', 'SAFE', 'FAULT')[s['state']]}, faults 0x{s['fault_bits']:02X}",
        ]
    else:
        lines += [
            f"  frames received {s['rx_frames']}, replies {s['tx_frames']}, commands {s['commands']}, "
            f"ignored {s['ignored_frames']}, slcan errors {s['slcan_errors']}",
            f"  motor timeouts (zero torque) {s['motor_timeouts']}, motor mode {s['motor_mode']}",
            f"  rx -> apply  {_ms(s['rx_to_apply_ms'])}",
        ]
    injected = {k: v for k, v in s["faults_injected"].items() if v}
    if injected:
        lines.append(f"  faults injected {injected}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    try:
        faults = Faults(drop_rate=args.drop_rate, corrupt_rate=args.corrupt_rate,
                        duplicate_rate=args.duplicate_rate, latency_ms=args.latency_ms,
                        jitter_ms=args.jitter_ms,
                        silences=[parse_silence(s) for s in args.silence],
                        error_bursts=[parse_window(s, "--error-burst") for s in args.error_burst],
                        bus_off=[parse_window(s, "--bus-off") for s in args.bus_off],
                        disconnect_after_s=args.disconnect_after,
                        temp_rise=parse_temp_rise(args.temp_rise) if args.temp_rise else None,
                        seed=args.seed)
        # Signals are caught from before the pty link exists (a caller may signal as soon as it sees
        # the link): one that arrives while the device starts stops it as soon as it runs.
        early: list[int] = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, frame: early.append(signum))
        common = dict(duration_s=args.duration, status_line=args.status,
                      start_angle_deg=args.start_angle, target_log=args.target_log,
                      knee={"min_angle_deg": args.joint_min, "max_angle_deg": args.joint_max})
        if args.link == "uart":
            sim = Simulator("uart", faults=faults, pty_link=args.pty_link, port=args.port,
                            baud=args.baud, wire_time=args.wire_time, frame_log=args.frame_log,
                            **common)
        else:
            sim = Simulator("can", faults=faults, interface=args.interface, channel=args.channel,
                            pty_link=args.pty_link, profile=args.profile, motor=args.motor,
                            motor_id=args.motor_id, gear_ratio=args.gear_ratio,
                            offset_rad=args.offset, motor_timeout_ms=args.motor_timeout_ms,
                            frame_time=args.frame_time, candump_log=args.candump_log,
                            mit_mode=not args.not_mit_mode, **common)
    except (FaultError, ValueError, RuntimeError, OSError) as exc:
        print(f"gaitcast-sim: error: {exc}", file=sys.stderr)
        return 2
    if args.realtime:
        print(f"gaitcast-sim: {set_realtime()}", file=sys.stderr, flush=True)
    print(f"gaitcast-sim: {args.link} device on {sim.path}", flush=True)

    def _stop(signum, frame):
        sim._stop.set()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    if early:
        sim._stop.set()
    sim.run()  # in this thread: returns on a signal or --duration
    summary = sim.summary()
    print(format_summary(summary), flush=True)
    if args.summary_json:
        with open(args.summary_json, "w") as f:
            json.dump(summary, f, indent=2, sort_keys=True)
    if sim.error is not None:
        print(f"gaitcast-sim: error: {sim.error!r}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
