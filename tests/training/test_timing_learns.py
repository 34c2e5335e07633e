"""The timing predictor learns the gait phase on synthetic data (activation is phase-locked there):
with a modest budget its circular phase error on an unseen subject falls well below the 0.25 cycles
of a constant guess (docs/model.md, "Timing predictor: error against the budget")."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.training import pipeline as pl  # noqa: E402
from gaitcast.training.steps import predict_phases, train_timing  # noqa: E402


def circular_mae(p, t):
    return float(np.mean(np.abs((p - t + 0.5) % 1.0 - 0.5)))


def test_timing_predictor_phase_error_is_far_below_chance(tiny_dataset, tiny_config):
    cfg = tiny_config(data={"max_windows": 120}, timing={"epochs": 4})
    train = tiny_dataset.select(subjects=["S01", "S02"])
    tr, _ = pl.dataset_windowset(train, cfg, "train", 0.2, 120)
    va, _ = pl.dataset_windowset(train, cfg, "val", 0.2, 120)
    te, _ = pl.dataset_windowset(tiny_dataset.select(subjects=["S03"]), cfg, "all", 0.0, 0)
    model, _ = train_timing(tr, va, cfg, None, False, False)
    ph = predict_phases(model, te)
    assert circular_mae(ph[:, 0], te.phase_start) < 0.12
    assert circular_mae(ph[:, 1], te.phase_end) < 0.12
    # a constant guess (the training phases' circular mean) is near 0.25 on the same windows
    const = np.full(len(te), np.angle(np.mean(np.exp(2j * np.pi * tr.phase_end))) / (2 * np.pi) % 1.0)
    assert circular_mae(const, te.phase_end) > 0.2
