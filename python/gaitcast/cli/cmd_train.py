"""`gaitcast train`: steps 1-3 (timing predictor, model, fine-tuning on a target) into a run folder."""
from __future__ import annotations

import sys
from gaitcast.data.dataset_args import add_format_arg, dataset_options
from gaitcast.data import load_dataset
from gaitcast.errors import ConfigError
from pathlib import Path
import json


def register(sub) -> None:
    p = sub.add_parser("train", help="train the timing predictor and a model into a run folder",
                       description="Train on a dataset (any supported format). With --target SUBJECT the "
                       "subject is held out: the others train steps 1-2, the start of its data fine-tunes "
                       "(step 3), the rest is left unseen for testing.")
    p.add_argument("--data", required=True, help="dataset: native folder, UCI file/folder, CSV or C3D")
    add_format_arg(p)
    p.add_argument("--out", required=True, help="run folder to write (created)")
    p.add_argument("--config", help="TOML file overriding training/defaults.toml")
    p.add_argument("--model", help="proposed, stcnn (baseline), lstm, tcn, transformer, timesnet, adabn, envelope")
    p.add_argument("--variant", help="switches of the proposed model, e.g. A,B,C or A,C or none; gaitcast adds R, D, U, S (docs/model.md)")
    p.add_argument("--epochs", type=int, help="epochs of steps 1 and 2 (early stopping still applies)")
    p.add_argument("--seed", type=int, help="random seed (runs are deterministic for a seed on CPU)")
    p.add_argument("--target", help="subject to hold out and fine-tune on (step 3)")
    p.add_argument("--subjects", help="comma-separated subjects to use (default: all)")
    p.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                   help="override any config key, e.g. --set optim.lr=0.001 (repeatable)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its checkpoints")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--dry-run", action="store_true",
                   help="print the resolved plan (subjects, windows, batches, epochs, optimizer steps) as "
                   "JSON and the config as TOML; train nothing, write nothing")
    p.set_defaults(func=run)


def run(args) -> int:
    from gaitcast.training.config import load_config, parse_set, to_toml  # deferred: torch (train extra)
    from gaitcast.training.plan import plan  # deferred: torch (train extra)
    from gaitcast.training.predict import held_out_accuracy  # deferred: torch (train extra)
    from gaitcast.training.run import split_target, train_pipeline  # deferred: torch (train extra)
    over = parse_set(args.set)
    if args.model:
        over.setdefault("model", {})["name"] = args.model
    if args.variant:
        over.setdefault("model", {})["variant"] = args.variant
    if args.epochs is not None:
        over.setdefault("main", {})["epochs"] = args.epochs
        over.setdefault("timing", {})["epochs"] = args.epochs
    if args.seed is not None:
        over.setdefault("optim", {})["seed"] = args.seed
    if args.target:
        over.setdefault("finetune", {})["target"] = args.target
    cfg = load_config(args.config, over)
    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not (args.resume or args.dry_run):
        raise ConfigError(f"run folder {out} already exists and is not empty; choose a new --out, "
                          "or pass --resume to continue it")
    ds = load_dataset(args.data, **dataset_options(args))
    if args.subjects:
        ds = ds.select(subjects=[s.strip() for s in args.subjects.split(",") if s.strip()])
    log = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    target = cfg["finetune"]["target"] or None
    if target:
        train, calib, test = split_target(ds, target, cfg)
        log(f"target {target}: {len(calib)} calibration part(s), {len(test)} recording(s) left for testing")
    else:
        train, calib = list(ds), []
    if args.dry_run:


        print(json.dumps(dict(plan(train, calib, cfg), data=str(args.data), out=str(out)), indent=1))
        print(to_toml(cfg))
        return 0
    run_ = train_pipeline(train, calib, cfg, out=out, resume=args.resume, progress=not args.quiet, log=log)
    if not args.quiet:
        for step, res in run_.steps.items():
            print(f"  {step}: " + ", ".join(f"{k} {v}" for k, v in res.items() if not isinstance(v, (list, dict))),
                  file=sys.stderr)
    if target and test:
        acc = held_out_accuracy(run_, test, train)
        m, b = acc["model"], acc["mean_predictor"]
        print(f"held-out {target} ({acc['n_windows']} windows of {len(test)} recording(s)):")
        print(f"  model           RMSE {m['rmse']:6.2f} deg  NRMSE {m['nrmse']:.3f}  R2 {m['r2']:6.3f}")
        print(f"  mean predictor  RMSE {b['rmse']:6.2f} deg  NRMSE {b['nrmse']:.3f}  R2 {b['r2']:6.3f}")
    if args.quiet:  # otherwise already logged; a warning is never silent (run.json "warnings")
        for w in run_.warnings:
            print(f"warning: {w}", file=sys.stderr)
    print(f"run written to {out}")
    return 0
