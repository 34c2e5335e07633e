"""`gaitcast demo [--quick] [--out DIR] [--link uart|can]`: the whole system, no hardware."""
from __future__ import annotations
from gaitcast.apps.demo import print_demo_summary, run_demo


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
    # w8 by default: the float32 hop is bound by reading 36.5 MB of weights (docs/bundle.md) and
    # cannot meet the latency goals; w8 changes the angle by < 0.1 deg.
    p.add_argument("--quantize", choices=("none", "int8", "w8"), default="w8",
                   help="bundle weights (gaitcast export --quantize): w8 (default) = 8-bit block "
                        "weights for the fully connected layers, about half the float32 compute for "
                        "< 0.1 deg of angle; none = float32")
    p.set_defaults(func=run)


def run(args) -> int:
    s = run_demo(args.out, quick=args.quick, link=args.link, quantize=args.quantize)
    print_demo_summary(s, args.out)
    return 0
