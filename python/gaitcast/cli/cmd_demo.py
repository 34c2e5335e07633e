"""`gaitcast demo [--quick] [--out DIR] [--link uart|can]`: the whole system, no hardware."""
from __future__ import annotations

from gaitcast.apps.demo import print_demo_summary, run_demo
from gaitcast.errors import ConfigError
from gaitcast.view.cli_args import add_view_option


def register(sub) -> None:
    p = sub.add_parser("demo", help="train, export, and run online against the simulated exoskeleton",
                       description="On synthetic data: train the proposed model (with its timing predictor when the "
                                   "variant has B or C) and the baseline on all subjects but one, export a bundle, start the "
                                   "exoskeleton simulator on a pseudo-terminal, stream the held-out "
                                   "subject in real time through the C++ loop, and write DIR/report.md, "
                                   "the figures and DIR/summary.json.")
    p.add_argument("--quick", action="store_true", help="small fast settings (about 3 minutes)")
    p.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    p.add_argument("--link", choices=("uart", "can"), default="uart",
                   help="UART at 921600 baud or CAN (slcan) at 1 Mbit/s, both emulated")
    # auto by default: which precision is fastest depends on the CPU's int8 kernels (docs/bundle.md,
    # "Choosing the precision"), so the demo measures it on this machine within 0.1 deg of float32.
    p.add_argument("--quantize", choices=("auto", "none", "int8", "w8", "w8c"), default="auto",
                   help="bundle weights (gaitcast export --quantize): auto (default) = the fastest of "
                        "float32, w8 and int8 on this machine whose RMSE vs float32 is within --budget; "
                        "none = float32; w8 / int8 = that scheme")
    p.add_argument("--budget", type=float, default=None,
                   help="--quantize auto: accuracy budget, deg RMSE vs float32 (default 0.1)")
    p.add_argument("--variant", default=None,
                   help="switches of the proposed model it deploys (default: gaitcast train's, A,D; the "
                        "paper's model is A,B,C; docs/model.md, \"Defaults\")")
    add_view_option(p, optional_port=True, what="watch the streamed session live")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.budget is not None and args.quantize != "auto":
        raise ConfigError("--budget only applies to --quantize auto")
    s = run_demo(args.out, quick=args.quick, link=args.link, quantize=args.quantize, budget_deg=args.budget,
                 view=args.view, view_public=args.view_public, variant=args.variant)
    print_demo_summary(s, args.out)
    return 0
