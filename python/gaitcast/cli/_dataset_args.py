"""Shared `--format` option for commands that take a dataset (any supported format, auto-detected)."""
from __future__ import annotations


def add_format_arg(parser) -> None:
    parser.add_argument("--format", choices=("native", "uci", "csv", "c3d"), default=None,
                        help="dataset format (default: detected from PATH)")
