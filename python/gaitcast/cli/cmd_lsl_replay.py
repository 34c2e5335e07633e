"""`gaitcast lsl-replay FILE --name NAME`: publish a recording as a Lab Streaming Layer stream."""
from __future__ import annotations

import signal
import sys
import threading
from gaitcast.online.lsl_outlet import LslReplay
from gaitcast.online.sources import load_recording


def register(sub) -> None:
    p = sub.add_parser("lsl-replay", help="publish a recording as an LSL stream (this machine only)",
                       description="Stream a recording's sEMG (and optionally its knee angle as "
                                   "NAME-angle) through Lab Streaming Layer in real time, on the "
                                   "loopback-only LSL configuration unless --lsl-config names another.")
    p.add_argument("file", help="recording or dataset path (any format gaitcast reads)")
    p.add_argument("--name", required=True, help="LSL stream name (the inlet uses lsl:NAME)")
    p.add_argument("--recording", help="SUBJECT/TRIAL when FILE holds several recordings")
    p.add_argument("--speed", type=float, default=1.0, help="replay rate (1 = real time)")
    p.add_argument("--loop", action="store_true", help="start over at the end, until Ctrl-C")
    p.add_argument("--with-angle", action="store_true", help="also publish the knee angle as NAME-angle")
    p.add_argument("--duration", type=float, help="stop after this many seconds of wall time")
    p.add_argument("--lsl-config", help="your own lsl_api.cfg instead of the loopback-only one")
    p.set_defaults(func=run)


def run(args) -> int:
    rec = load_recording(args.file, args.recording)
    pub = LslReplay(rec, args.name, speed=args.speed, with_angle=args.with_angle,
                    lsl_config=args.lsl_config)
    stop = threading.Event()

    def on_signal(signum, frame):
        pub.stop()
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if args.duration:
        timer = threading.Timer(args.duration, pub.stop)
        timer.daemon = True
        timer.start()
    print(f"lsl-replay: publishing {rec.key} ({rec.n_channels} ch {','.join(rec.channels)} at "
          f"{rec.emg_fs:g} Hz, {rec.duration_s:.1f} s) as LSL stream {args.name!r}"
          f"{' and ' + args.name + '-angle' if args.with_angle else ''}, speed {args.speed:g}x",
          flush=True)
    n = pub.run(loop=args.loop)
    pub.close()
    print(f"lsl-replay: pushed {n} samples ({n / rec.emg_fs:.1f} s of data)", file=sys.stderr)
    return 0
