"""`gaitcast explain --run RUN --data DATA [--recording S/T] --out DIR`: DeepLIFT attributions."""
from __future__ import annotations
from gaitcast.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("explain", help="DeepLIFT attributions of a run's predicted angle (Figs. 10, 11)",
                       description="Attribute the predicted knee angle to every input sample with DeepLIFT "
                                   "(rescale rule), with and without the activation filter, against the all-zero "
                                   "z-scored window; write Fig. 10 heatmaps, Fig. 11 per-muscle shares in stance "
                                   "and swing, shares.csv, explain.json and explain.md (docs/model.md).")
    p.add_argument("--run", required=True, help="a run folder written by gaitcast train (proposed or baseline)")
    p.add_argument("--data", required=True, help="a dataset gaitcast reads, at the run's rate and channels")
    p.add_argument("--format", help="dataset format (default: detected)")
    p.add_argument("--recording", help="SUBJECT or SUBJECT/TRIAL (default: the run's target subject's recordings, "
                                       "else the first recording)")
    p.add_argument("--max-windows", type=int, default=300,
                   help="labelled windows per recording, evenly spaced (default 300)")
    p.add_argument("--out", required=True, help="folder to write")
    p.set_defaults(func=run)


def run(args) -> int:

    if args.max_windows < 1:
        raise ConfigError(f"--max-windows must be >= 1, got {args.max_windows}")
    try:
        from gaitcast.training.explain.explain import explain  # deferred: torch (train extra)
    except ImportError as exc:
        raise ConfigError(f"gaitcast explain needs the train extra (torch): {exc}") from exc
    explain(args.run, args.data, args.out, args.recording, args.max_windows, args.format)
    return 0
