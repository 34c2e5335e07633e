"""Tiny synthetic data and configs for the training tests (behaviour, not shapes: 3 channels,
0.3 s windows at 1 kHz, a few dozen windows per recording)."""
import warnings

import pytest

TINY = {
    "data": {"window_s": 0.3, "stride_s": 0.05, "horizon_s": 0.05, "max_windows": 48, "val_fraction": 0.2},
    "optim": {"batch_size": 32, "threads": 1, "lr": 0.002},
    "timing": {"epochs": 2, "patience": 0},
    "main": {"epochs": 2, "patience": 0},
    "finetune": {"epochs": 1},
}


@pytest.fixture(scope="session")
def tiny_tables():
    return {t: dict(v) for t, v in TINY.items()}


@pytest.fixture(scope="session")
def tiny_dataset():
    from gaitcast.data.synth import generate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return generate(subjects=3, speeds=(3.0,), trials=1, duration_s=14, channels=("RF", "BF", "VL"),
                        emg_fs=1000.0, angle_fs=100.0, seed=0)


@pytest.fixture(scope="session")
def tiny_config():
    from gaitcast.training.config import load_config

    def make(**tables):
        over = {t: dict(v) for t, v in TINY.items()}
        for t, v in tables.items():
            over.setdefault(t, {}).update(v)
        return load_config(overrides=over)
    return make
