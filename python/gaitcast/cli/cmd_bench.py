"""`gaitcast bench NAME`: benchmarks that print figures and a ratio against a reference measured in
the same run. Each module `gaitcast.apps.bench.<name>` provides `register(subparsers)`."""
from __future__ import annotations

import importlib
import pkgutil

import gaitcast.apps.bench as bench_pkg


def register(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark (dsp, train, runtime, link, online)")
    bsub = p.add_subparsers(dest="bench", metavar="NAME")
    for info in sorted(pkgutil.iter_modules(bench_pkg.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"gaitcast.apps.bench.{info.name}").register(bsub)
    p.set_defaults(func=lambda args: p.print_help() or 2)
