"""`gaitcast export --run RUN --out BUNDLE`: a trained run -> timing.onnx + model.onnx + manifest.json."""
from __future__ import annotations

import sys
from gaitcast.bundle.choice import DEFAULT_BUDGET_DEG, DEFAULT_HOPS, format_choice
from gaitcast.data.dataset_args import add_format_arg, dataset_options
from gaitcast.data.loaders import load_dataset, pick_recording
from gaitcast.errors import ConfigError
from gaitcast.limits import DEFAULT_LIMITS
from pathlib import Path
import json


def register(sub) -> None:
    p = sub.add_parser("export", help="export a trained run to a runtime bundle (ONNX + manifest)",
                       description="Trace the timing predictor and the main model to ONNX (opset 17), check "
                                   "ONNX Runtime against torch, and write BUNDLE/manifest.json (docs/bundle.md).")
    p.add_argument("--run", required=True, help="a run folder written by gaitcast train")
    p.add_argument("--out", required=True, help="bundle folder to write")
    p.add_argument("--force", action="store_true", help="replace an existing bundle")
    p.add_argument("--data", help="a dataset at the run's rate: real windows for the ONNX-vs-torch check and, "
                                  "with --quantize, the recording whose true angle measures the accuracy cost")
    add_format_arg(p)
    p.add_argument("--recording", help="SUBJECT/TRIAL in --data for those checks (default: the first recording of "
                                       "the run's target subject, else the first)")
    d = DEFAULT_LIMITS
    p.add_argument("--min-angle", type=float, help=f"joint limit, deg (default {d.min_deg:g})")
    p.add_argument("--max-angle", type=float, help=f"joint limit, deg (default {d.max_deg:g})")
    p.add_argument("--max-rate", type=float, help=f"rate limit, deg/s (default {d.max_rate_deg_s:g}; must be > 0: "
                                                  "the rate limit cannot be switched off)")
    p.add_argument("--saturation", type=float, help="raw |value| at or above which a sample is saturated (default: off)")
    p.add_argument("--quantize", choices=("none", "int8", "w8", "w8c", "auto"), default=None,
                   help="none (float32, default); w8: the large fully connected weights as 8-bit blocks "
                        "(MatMulNBits), the rest float32; w8c: the same layers int8 per output channel "
                        "(DynamicQuantizeMatMul: ONNX Runtime's int8 GEMM kernels); int8: dynamic int8 of every "
                        "MatMul/Gemm. Its deviation "
                        "from torch (and with --data its RMSE cost) is recorded in manifest.json. auto: export "
                        "each of --candidates, time them on this machine and keep the fastest whose RMSE vs "
                        "float32 on --data is within --budget (the figures go in manifest.json precision_choice)")
    p.add_argument("--budget", type=float, default=None,
                   help="--quantize auto: accuracy budget, deg RMSE of the raw angle vs float32 (default 0.1)")
    p.add_argument("--candidates", default=None,
                   help="--quantize auto: comma-separated kinds to choose from (default none,w8,w8c,int8; "
                        "float32 is always measured, as the accuracy reference)")
    p.add_argument("--choose-hops", type=int, default=None,
                   help="--quantize auto: hops timed per candidate (default 2000, in 5 interleaved rounds)")
    p.add_argument("--int8", action="store_true", help="same as --quantize int8 (kept for old scripts)")
    p.set_defaults(func=run)


def _recording(ds, key, target):
    if key is None and target is not None:
        for r in ds.recordings:
            if r.subject == target:
                return r
    return pick_recording(ds, key)


def run(args) -> int:
    from gaitcast.training.export import export_run  # deferred: torch (train extra)
    kind = args.quantize or "none"
    if args.int8:
        if kind not in ("none", "int8"):
            raise ConfigError(f"--int8 and --quantize {kind} ask for two schemes; pass only --quantize {kind}")
        if args.quantize is None:
            print("gaitcast export: --int8 is --quantize int8 (see --quantize w8: same speed, smaller error)",
                  file=sys.stderr)
        kind = "int8"
    safety = {k: v for k, v in (("min_angle_deg", args.min_angle), ("max_angle_deg", args.max_angle),
                                ("max_rate_deg_s", args.max_rate)) if v is not None}
    quality = {"saturation_abs": args.saturation} if args.saturation is not None else None
    raw = rec = None
    if args.data:

        target = json.loads((Path(args.run) / "run.json").read_text()).get("target") \
            if (Path(args.run) / "run.json").is_file() else None
        rec = _recording(load_dataset(args.data, **dataset_options(args)), args.recording, target)
        raw = rec.emg
    elif args.recording:
        raise ConfigError("--recording needs --data")
    auto_opts = {k: v for k, v in (("--budget", args.budget), ("--candidates", args.candidates),
                                   ("--choose-hops", args.choose_hops)) if v is not None}
    if auto_opts and kind != "auto":
        raise ConfigError(f"{', '.join(auto_opts)} only apply to --quantize auto")
    if kind == "auto":
        if rec is None:
            raise ConfigError("--quantize auto measures each precision's accuracy cost on a recording: pass --data "
                              "DATA (and optionally --recording SUBJECT/TRIAL)")
        choice = {"budget_deg": DEFAULT_BUDGET_DEG if args.budget is None else args.budget,
                  "candidates": args.candidates, "hops": args.choose_hops or DEFAULT_HOPS,
                  "log": lambda m: print(m, flush=True)}
        parity = export_run(args.run, args.out, safety=safety, quality=quality, overwrite=args.force, data_raw=raw,
                            quantize="auto", accuracy_recording=rec, choice=choice)
        pc = parity.pop("precision_choice")
        print(format_choice(pc))
        kind = pc["chosen"]
    else:
        parity = export_run(args.run, args.out, safety=safety, quality=quality, overwrite=args.force, data_raw=raw,
                            quantize=kind, accuracy_recording=rec if kind != "none" else None)
    print(f"gaitcast export: wrote {args.out} (ONNX Runtime vs torch: "
          + ", ".join(f"{k} {v:.2e}" for k, v in parity.items() if not isinstance(v, dict)) + ")")
    if kind != "none":
        q = parity[kind]
        print(f"  {kind}: " + ", ".join(f"{k} {v:.2e}" for k, v in q.items() if isinstance(v, float)))
        if "accuracy" in q:
            a = q["accuracy"]
            print(f"  accuracy on {a['test']} ({a['predictions']} predictions): RMSE float32 {a['rmse_fp32_deg']:.3f} deg, "
                  f"{kind} {a['rmse_quantized_deg']:.3f} deg, dRMSE {a['delta_rmse_deg']:+.4f} deg, "
                  f"max |{kind} - float32| {a['angle_dev_vs_fp32_max_deg']:.4f} deg")
    return 0
