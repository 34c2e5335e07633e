"""`gaitcast demo [--quick] [--out DIR] [--link uart|can]`: the whole system, no hardware."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demo", help="train, export, and run online against the simulated exoskeleton",
                       description="On synthetic data: train the timing predictor, the proposed model and "
                                   "the baseline on all subjects but one, export a bundle, start the "
                                   "exoskeleton simulator on a pseudo-terminal, stream the held-out "
                                   "subject in real time through the C++ loop, and write DIR/report.md, "
                                   "the figures and DIR/summary.json.")
    p.add_argument("--quick", action="store_true", help="small fast settings (about 3 minutes)")
    p.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    p.add_argument("--link", choices=("uart", "can"), default="uart",
                   help="UART at 921600 baud or CAN (slcan) at 1 Mbit/s, both emulated")
    p.add_argument("--quantize", choices=("none", "int8", "w8"), default="none",
                   help="export the bundle with quantised weights (gaitcast export --quantize): about "
                        "half the runtime's compute, which the 5 ms latency goal needs on this machine")
    p.set_defaults(func=run)


def run(args) -> int:
    from gaitcast.online.demo import print_demo_summary, run_demo

    s = run_demo(args.out, quick=args.quick, link=args.link, quantize=args.quantize)
    print_demo_summary(s, args.out)
    return 0
