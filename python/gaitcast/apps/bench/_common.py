"""Shared helpers for benchmark commands."""
from __future__ import annotations

import json
import os
from pathlib import Path


def add_json_arg(parser) -> None:
    parser.add_argument("--json", metavar="FILE", help="also write the figures to FILE as JSON")


def write_json(path: str | None, figures: dict) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(figures, indent=2, sort_keys=True) + "\n")


def pin_one_core() -> None:
    """Keep the measured process on one core, as the goals are stated per core."""
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass
