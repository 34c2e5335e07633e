"""`gaitcast bundle choose`: the precision choice of `gaitcast export --quantize auto`, made on the
machine that will run the bundle, from candidate bundles exported elsewhere (no torch needed)."""
from __future__ import annotations

import json
from pathlib import Path

from gaitcast.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("bundle", help="work with exported bundles (choose a precision on this machine)")
    bsub = p.add_subparsers(dest="bundle_command", required=True)
    c = bsub.add_parser("choose", help="time candidate bundles here and keep the fastest within an accuracy budget",
                        description="Candidates are exports of the same run (gaitcast export --quantize none|w8|int8), "
                                    "float32 among them (the accuracy reference). Each is timed through the C++ "
                                    "runtime on this machine and scored on --data (RMSE of the raw angle vs float32); "
                                    "the fastest within --budget is copied to --out with the figures in "
                                    "manifest.json precision_choice (docs/bundle.md, 'Choosing the precision').")
    c.add_argument("candidates", nargs="+", metavar="BUNDLE", help="candidate bundle folders")
    c.add_argument("--data", required=True, help="a dataset with the bundle's channels: the accuracy recording")
    c.add_argument("--recording", help="SUBJECT/TRIAL in --data (default: the first); SUBJECT alone pools its trials")
    c.add_argument("--out", required=True, help="bundle folder to write (the chosen candidate + precision_choice)")
    c.add_argument("--budget", type=float, default=None, help="deg RMSE vs float32 (default 0.1)")
    c.add_argument("--hops", type=int, default=None, help="hops timed per candidate (default 2000)")
    c.add_argument("--force", action="store_true", help="replace an existing --out")
    c.set_defaults(func=run_choose)


def run_choose(args) -> int:
    from gaitcast.bundle.choice import (  # deferred: the runtime's modules, not loaded to build the parser
        DEFAULT_BUDGET_DEG, DEFAULT_HOPS, bundle_kind, format_choice, measure_and_choose, write_chosen)
    from gaitcast.bundle.manifest import read_manifest  # deferred: as above
    from gaitcast.data.loaders import pick_recording  # deferred: as above
    from gaitcast.data.loaders import load_dataset  # deferred: as above

    folders = {}
    for c in args.candidates:
        kind = bundle_kind(read_manifest(c))
        if kind in folders:
            raise ConfigError(f"{c} and {folders[kind]} are both {kind!r}: pass one bundle per precision")
        folders[kind] = Path(c)
    ds = load_dataset(args.data)
    if args.recording and "/" not in args.recording:
        recs = [r for r in ds.recordings if r.subject == args.recording]
        if not recs:
            raise ConfigError(f"no recording of subject {args.recording!r} in {args.data}")
    else:
        recs = [pick_recording(ds, args.recording)]
    choice = measure_and_choose(folders, recs, DEFAULT_BUDGET_DEG if args.budget is None else args.budget,
                                args.hops or DEFAULT_HOPS, log=lambda m: print(m, flush=True))
    write_chosen(folders, choice, args.out, overwrite=args.force)
    print(format_choice(choice))
    print(f"gaitcast bundle choose: wrote {args.out} ({json.dumps(choice['chosen'])})")
    return 0
