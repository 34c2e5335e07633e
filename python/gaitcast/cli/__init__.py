"""The `gaitcast` command line: a thin shell over the library.

Each `cmd_*.py` module in this package adds one top-level subcommand through
`register(subparsers)`; the parser it adds sets `func` to a callable taking the parsed args and
returning an exit code. Modules import their heavy dependencies (torch, onnxruntime) inside `func`,
so `gaitcast --help` works without them.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from gaitcast import __version__
from gaitcast.errors import GaitcastError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaitcast", description="Knee-angle prediction from sEMG for exoskeletons."
    )
    parser.add_argument("--version", action="version", version=f"gaitcast {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            importlib.import_module(f"{__name__}.{info.name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except GaitcastError as exc:
        print(f"gaitcast: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gaitcast: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
