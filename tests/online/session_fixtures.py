"""Shared pieces of the online session tests: the runtime's fixture bundle (real ONNX models run by
the C++ runtime), a matching recording, and a simulator on a pseudo-terminal."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
BUNDLE = REPO / "tests" / "runtime" / "data" / "decoupled"
RECORDING_CSV = REPO / "tests" / "runtime" / "data" / "recording.csv"


def need_runtime():
    try:
        import gaitcast.runtime  # noqa: F401
    except ImportError as exc:  # pragma: no cover - the runtime is part of the build
        pytest.skip(f"gaitcast.runtime not built: {exc}")
    if not BUNDLE.is_dir():
        pytest.skip(f"runtime fixture bundle missing at {BUNDLE}")


def bundle_recording(repeats: int = 1, seed: int = 0, channels=("RF", "VL", "BF")):
    """The runtime fixture's raw recording (3 channels at 500 Hz, 3 s), tiled, with a knee angle."""
    from gaitcast.data.recording import Recording

    x = np.loadtxt(RECORDING_CSV, delimiter=",", skiprows=1, dtype=np.float32)
    x = np.concatenate([x] * repeats)
    t = np.arange(int(x.shape[0] / 500.0 * 100)) / 100.0
    angle = 30 + 20 * np.sin(2 * np.pi * t)
    return Recording(x[:, :len(channels)], 500.0, angle, 100.0, channels, "S01", f"T{seed}", 3.0,
                     {"emg_units": "V"})


def save_recording(rec, folder) -> Path:
    from gaitcast.data.native import save_dataset
    from gaitcast.data.recording import Dataset

    save_dataset(Dataset([rec]), folder)
    return Path(folder)
