"""`gaitcast evaluate`: run an experiment grid (protocols x models x variants x thresholds x target
trials x seeds) into an experiment folder, resumably, locally or on a Dask cluster; write
results.json, results.csv and report.md (docs/evaluation.md)."""
from __future__ import annotations

import argparse

from gaitcast.data.dataset_args import add_format_arg, dataset_options

import sys
from gaitcast.evaluation import grid
from gaitcast.evaluation.experiment import load_results, run_experiment
from gaitcast.evaluation.report import write_report
from gaitcast.evaluation.store import Store


def _list(conv=str):
    def parse(text):
        items = [t.strip() for t in text.split(",") if t.strip()]
        try:
            return [conv(t) for t in items]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {conv.__name__}, got {text!r}")
    return parse


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="run an evaluation grid and write results.json + report.md",
                       description=__doc__)
    p.add_argument("--data", help="dataset (native folder, UCI folder/file, CSV, C3D)")
    add_format_arg(p)
    p.add_argument("--out", required=True, help="experiment folder (created; re-running resumes it)")
    p.add_argument("--grid", metavar="TOML", help="grid declaration ([grid] table); options below override it")
    p.add_argument("--protocol", choices=("loso", "paper", "trials"),
                   help="loso (target trials calibrate step 3), paper (target trials in steps 1-2, no step 3), "
                        "trials (within subject)")
    p.add_argument("--target-trials", type=_list(int), metavar="K,...", help="target trials, e.g. 0,1,2,3 (loso, paper)")
    p.add_argument("--models", type=_list(), metavar="M,...",
                   help="proposed,baseline,lstm,tcn,transformer,timesnet,adabn,envelope,ridge,mean or module:function")
    p.add_argument("--variants", type=_list(), metavar="V,...", help="proposed-model switches, e.g. ABC,AB,A,none")
    p.add_argument("--thresholds", type=_list(), metavar="T,...", help="activation thresholds: q1,mean,q3")
    p.add_argument("--subjects", type=_list(), metavar="S,...", help="target subjects (default: all)")
    p.add_argument("--seeds", type=_list(int), metavar="N,...")
    p.add_argument("--epochs", type=int, help="training epochs (default: the training config's)")
    p.add_argument("--calib-fraction", type=float, dest="calib_fraction",
                   help="one-recording datasets: the target's calibration part (default 0.3)")
    p.add_argument("--gap", type=float, dest="gap_s", help="seconds between calibration and test parts "
                   "(>= one window; default window + horizon)")
    p.add_argument("--folds", type=int, help="trials protocol: number of folds")
    p.add_argument("--window", type=float, dest="window_s", help="window length in s (default 1.0)")
    p.add_argument("--stride", type=float, dest="stride_s", help="window stride in s (default 0.05)")
    p.add_argument("--horizon", type=float, dest="horizon_s", help="prediction horizon in s (default 0.05)")
    p.add_argument("--reference", help="model the paired test compares against (default baseline)")
    p.add_argument("--backend", choices=("local", "dask", "serial"), default="local",
                   help="local process pool (default), Dask distributed, or in-process")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://10.0.0.5:8786 (implies --backend dask)")
    p.add_argument("--workers", type=int, help="parallel units (local pool / LocalCluster); default: CPU count")
    p.add_argument("--threads", type=int, default=1, help="threads per unit (torch/BLAS), default 1")
    p.add_argument("--no-retry-failed", action="store_true", help="leave units that failed before as failed")
    p.add_argument("--report-only", action="store_true", help="only rebuild report.md from EXP/results.json")
    p.add_argument("--collect", action="store_true",
                   help="run nothing: rebuild results.json/csv and report.md from the finished units in EXP")
    p.add_argument("--quiet", action="store_true", help="no per-unit progress lines")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.report_only:

        path = write_report(args.out, load_results(args.out), Store(args.out))
        print(f"report: {path}")
        return 0
    toml = grid.load_toml(args.grid) if args.grid else {}
    keys = ("data", "format", "protocol", "target_trials", "models", "variants", "thresholds", "subjects",
            "seeds", "epochs", "calib_fraction", "gap_s", "folds", "window_s", "stride_s", "horizon_s",
            "reference")
    opts = {k: v for k, v in dataset_options(args).items() if k != "format" and v}
    spec = grid.make_spec(toml, **{k: getattr(args, k) for k in keys},
                          data_options={**toml.get("data_options", {}), **opts} or None)
    results, summary = run_experiment(spec, args.out, backend=args.backend, workers=args.workers,
                                      scheduler=args.scheduler, threads=args.threads, quiet=args.quiet,
                                      retry_failed=not args.no_retry_failed, collect_only=args.collect)
    print(f"evaluate: {summary.total} units: {summary.skipped} skipped (finished before), "
          f"{summary.done} run, {len(summary.failed)} failed; {args.out}/results.json, {args.out}/report.md")
    if summary.failed:
        for u, err in summary.failed[:10]:
            print(f"  FAILED {u['model']}/{u['variant']} k={u['target_trials']} thr={u['threshold']} "
                  f"seed={u['seed']} {u['fold']}: {err}  ({args.out}/cells/{u['hash']}/error.txt)",
                  file=sys.stderr)
        if len(summary.failed) > 10:
            print(f"  ... and {len(summary.failed) - 10} more (results.json 'failed')", file=sys.stderr)
        return 1
    return 0
