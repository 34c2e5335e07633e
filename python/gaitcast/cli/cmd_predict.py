"""`gaitcast predict --bundle B --data RECORDING --engine cpp|onnx|torch --out preds.csv`.

cpp: the C++ runtime (gaitcast.Runtime), fed in blocks like a live stream; onnx: onnxruntime from
Python over the bundle's files; torch: the trained run's own networks (--run, default the run named
in the bundle's provenance). All three share the windows, mask slice, hold policy and safety rules.
"""
from __future__ import annotations

from pathlib import Path
from gaitcast import predict
from gaitcast.bundle.manifest import read_manifest
from gaitcast.data.dataset_args import add_format_arg, dataset_options
from gaitcast.data.loaders import load_dataset, pick_recording
from gaitcast.errors import BundleError, ConfigError


def register(sub) -> None:
    p = sub.add_parser("predict", help="predict the knee angle for a recording with a bundle",
                       description=__doc__.split("\n\n")[1] if __doc__ else None)
    p.add_argument("--bundle", required=True, help="bundle folder (gaitcast export)")
    p.add_argument("--data", required=True, help="a recording or dataset (any supported format)")
    add_format_arg(p)
    p.add_argument("--recording", help="SUBJECT/TRIAL to use when --data holds several (default: the first)")
    p.add_argument("--engine", choices=("cpp", "onnx", "torch"), default="cpp")
    p.add_argument("--run", help="trained run for --engine torch (default: the bundle's provenance run)")
    p.add_argument("--block", default=None,
                   help="cpp engine: samples per call, or 'random' (default: one stride)")
    p.add_argument("--out", required=True, help="CSV to write (sample_index, angle_deg, pattern, mu, sigma, "
                                                "phase_start, phase_end, flags)")
    p.set_defaults(func=run)


def run(args) -> int:
    bundle = Path(args.bundle)
    man = read_manifest(bundle)  # the runtime's own checks, for every engine
    rec = pick_recording(load_dataset(args.data, **dataset_options(args)), args.recording)
    raw = predict.recording_for_bundle(rec, man)
    if args.engine == "cpp":
        block = args.block
        if block not in (None, "random"):
            try:
                block = int(block)
            except ValueError:
                raise ConfigError(f"--block must be a number of samples or 'random', got {block!r}") from None
            if block < 1:
                raise ConfigError(f"--block must be >= 1, got {block}")
        res = predict.runtime_predict(bundle, raw, block)
    elif args.engine == "onnx":
        res = predict.offline_predict(man, raw, *predict.onnx_functions(bundle))
    else:
        run_path = args.run or (man.get("provenance") or {}).get("run")
        if not run_path or not Path(run_path).exists():
            raise BundleError(f"--engine torch needs the trained run: pass --run RUN (the bundle names {run_path!r})")
        from gaitcast.training.export import main_export_module, torch_functions  # deferred: torch (train extra)
        from gaitcast.training.run_folder import load_run  # deferred: torch (train extra)

        r = load_run(run_path)
        timing = r.export_modules()[0] if man["models"].get("timing") else None
        model = main_export_module(r.model)
        res = predict.offline_predict(man, raw, *torch_functions(timing, model, man["variant"]["decoupled"]))
    predict.write_csv(args.out, res)
    n = len(res["sample_index"])
    held = int(((res["flags"] & 8) > 0).sum()) if n else 0
    print(f"gaitcast predict: {n} predictions ({held} held) for {rec.subject}/{rec.trial} with the "
          f"{args.engine} engine -> {args.out}")
    return 0
