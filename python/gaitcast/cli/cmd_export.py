"""`gaitcast export --run RUN --out BUNDLE`: a trained run -> timing.onnx + model.onnx + manifest.json."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("export", help="export a trained run to a runtime bundle (ONNX + manifest)",
                       description="Trace the timing predictor and the main model to ONNX (opset 17), check "
                                   "ONNX Runtime against torch, and write BUNDLE/manifest.json (docs/bundle.md).")
    p.add_argument("--run", required=True, help="a run folder written by gaitcast train")
    p.add_argument("--out", required=True, help="bundle folder to write")
    p.add_argument("--force", action="store_true", help="replace an existing bundle")
    p.add_argument("--data", help="a recording at the run's rate: real windows for the ONNX-vs-torch check")
    p.add_argument("--min-angle", type=float, help="joint limit, deg (default -5)")
    p.add_argument("--max-angle", type=float, help="joint limit, deg (default 120)")
    p.add_argument("--max-rate", type=float, help="rate limit, deg/s (default 800; 0 = off)")
    p.add_argument("--saturation", type=float, help="raw |value| at or above which a sample is saturated (default: off)")
    p.add_argument("--int8", action="store_true",
                   help="quantise the models' weights to int8 (faster hop; its deviation from torch is recorded)")
    p.set_defaults(func=run)


def run(args) -> int:
    from gaitcast.export import export_run

    safety = {k: v for k, v in (("min_angle_deg", args.min_angle), ("max_angle_deg", args.max_angle),
                                ("max_rate_deg_s", args.max_rate)) if v is not None}
    quality = {"saturation_abs": args.saturation} if args.saturation is not None else None
    raw = None
    if args.data:
        from gaitcast.data.loaders import load_dataset

        ds = load_dataset(args.data)
        raw = ds.recordings[0].emg
    parity = export_run(args.run, args.out, safety=safety, quality=quality, overwrite=args.force, data_raw=raw,
                        int8=args.int8)
    print(f"gaitcast export: wrote {args.out} (ONNX Runtime vs torch: "
          + ", ".join(f"{k} {v:.2e}" for k, v in parity.items() if not isinstance(v, dict)) + ")")
    if "int8" in parity:
        print("  int8: " + ", ".join(f"{k} {v:.2e}" for k, v in parity["int8"].items() if not isinstance(v, str)))
    return 0
