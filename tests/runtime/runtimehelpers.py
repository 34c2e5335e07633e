"""Shared helpers of the runtime tests (the checked-in fixtures of make_runtime_bundles.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
SMALL = dict(C=4, fs=400.0, L=200, S=20, H=20)  # 0.5 s windows every 50 ms at 400 Hz
SMALL_CHANNELS = ("RF", "VL", "TA", "BF")


def read_expected(name: str) -> np.ndarray:
    return np.genfromtxt(DATA / f"expected_{name}.csv", delimiter=",", names=True)


def fixture_recording() -> np.ndarray:
    return np.loadtxt(DATA / "recording.csv", delimiter=",", skiprows=1, dtype=np.float32)


