"""`gaitcast calibrate --bundle B --source ... --out B2`: the paper's online calibration."""
from __future__ import annotations
from gaitcast.apps.calibrate import calibrate_bundle
from gaitcast.online.labels import FileLabels, LslAngleLabels
from gaitcast.online.sources import open_source
import json


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate a bundle to the wearer: new statistics + Step 3",
                       description="Record --rest-s seconds (normalisation statistics) and a --walk-s "
                                   "second walk with knee-angle labels (Step 3 fine-tuning), and write "
                                   "a new bundle with its provenance. Labels: the replay source's own "
                                   "angle by default, --labels lsl:NAME (a second stream) or --labels FILE.")
    p.add_argument("--bundle", required=True)
    p.add_argument("--source", required=True, help="replay:PATH[?...] or lsl:NAME (as gaitcast run)")
    p.add_argument("--out", required=True, help="the new bundle folder")
    p.add_argument("--labels", help="lsl:NAME or PATH[?recording=S/T] (default: the replay source's angle)")
    p.add_argument("--rest-s", type=float, default=20.0, help="statistics recording (default 20 s)")
    p.add_argument("--walk-s", type=float, default=10.0, help="labelled walk (default 10 s)")
    p.add_argument("--run", help="the bundle's trained run folder (default: from its provenance)")
    p.add_argument("--epochs", type=int, help="fine-tuning epochs (default: the run's finetune.epochs)")
    p.add_argument("--no-finetune", action="store_true", help="new statistics only (no torch needed)")
    p.add_argument("--lsl-config", help="your own lsl_api.cfg instead of the loopback-only one")
    p.set_defaults(func=run)


def run(args) -> int:
    labels = None
    if args.labels:
        if args.labels.startswith("lsl:"):

            labels = LslAngleLabels(args.labels[4:], lsl_config=args.lsl_config)
        else:

            path, _, q = args.labels.partition("?")
            key = dict(x.split("=", 1) for x in q.split("&") if "=" in x).get("recording") if q else None
            labels = FileLabels(path, key)
    source = open_source(args.source, lsl_config=args.lsl_config)
    try:
        prov = calibrate_bundle(args.bundle, source, args.out, rest_s=args.rest_s, walk_s=args.walk_s,
                                labels=labels, run=args.run, finetune=not args.no_finetune,
                                epochs=args.epochs, source_spec=args.source)
    finally:
        source.close()
    print(f"calibrated bundle written to {args.out}")
    print(json.dumps({k: prov[k] for k in ("source", "rest_s", "walk_s", "finetune")}, default=str))
    return 0
