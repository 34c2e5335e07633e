"""Diagnostics read back from units: the circular phase error and the convergence count."""
import json

import pytest

from gaitcast.training import diagnostics
from gaitcast.evaluation.store import Store


def test_circular_phase_error_wraps():
    assert diagnostics.circular_mae([0.95, 0.5], [0.05, 0.25]) == pytest.approx((0.1 + 0.25) / 2)
    assert diagnostics.circular_mae([0.0], [0.5]) == pytest.approx(0.5)


def test_convergence_counts_units_still_improving(tmp_path):
    store = Store(tmp_path)
    for i, (best, run) in enumerate([(2, 2), (1, 2), (2, 2)]):
        u = {"hash": f"h{i}", "model": "proposed", "variant": "ABC", "fold": f"S{i}"}
        store.mark_running(u, "r")
        store.save_done(u, {"metrics": {}, "predictions": {}}, "r")
        (store.work_dir(u["hash"]) / "run.json").write_text(json.dumps(
            {"steps": {"main": {"best_val": 1.0 + i, "best_epoch": best, "epochs_run": run}}}))
    conv = diagnostics.convergence(store)
    assert conv == {"proposed ABC": {"main": {"units": 3, "at_last_epoch": 2, "best_val_mean": 2.0}}}
