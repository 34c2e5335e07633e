import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
CHANNELS = ("RF", "VL", "TA", "BF")


@pytest.fixture(scope="session")
def multi_trial(tmp_path_factory):
    """3 subjects x 2 speeds x 3 trials of 12 s, 4 channels at 1000 Hz, saved as a native dataset."""
    from gaitcast.data import save_dataset, synth

    ds = synth.generate(subjects=3, speeds=(3.0, 4.0), trials=3, duration_s=12, channels=CHANNELS,
                        emg_fs=1000, angle_fs=100, seed=1)
    path = tmp_path_factory.mktemp("multi") / "data"
    save_dataset(ds, path)
    return ds, path


@pytest.fixture(scope="session")
def one_recording(tmp_path_factory):
    """3 subjects with one 40 s recording each (the UCI layout), saved as a native dataset."""
    from gaitcast.data import save_dataset, synth

    ds = synth.generate(subjects=3, speeds=(3.5,), trials=1, duration_s=40, channels=CHANNELS,
                        emg_fs=1000, angle_fs=1000, seed=2)
    path = tmp_path_factory.mktemp("one") / "data"
    save_dataset(ds, path)
    return ds, path


@pytest.fixture
def helpers_on_path(monkeypatch):
    """Make tests/evaluation/evalhelpers.py importable here and in spawned worker processes."""
    monkeypatch.syspath_prepend(str(HERE))
    old = __import__("os").environ.get("PYTHONPATH", "")
    monkeypatch.setenv("PYTHONPATH", str(HERE) + (":" + old if old else ""))
    sys.modules.pop("evalhelpers", None)
    return HERE
