"""The adapter to gaitcast.training: a real (tiny) proposed-model training per unit, its config
resolved from the unit, and the leakage rule for it (the fitted state ignores the test part)."""
import pytest

torch = pytest.importorskip("torch")

from gaitcast.evaluation import cell  # noqa: E402
from gaitcast.training.evaluation_models import training_config  # noqa: E402

from test_leakage import altered, unit  # noqa: E402

TINY = {"data": {"max_windows": 6}, "finetune": {"epochs": 1}, "optim": {"batch_size": 16}}


def tiny(path, **kw):
    u = unit(path, model="proposed", variant="ABC", threshold="mean", **kw)
    u.update(epochs=1, train=TINY, threads=1)
    return u


def test_unit_axes_reach_the_training_config():
    u = dict(unit("x", model="proposed", variant="AC", threshold="q3"), epochs=3, seed=7, train=TINY)
    cfg = training_config(u)
    assert cfg["model"]["name"] == "proposed" and cfg["model"]["variant"] == "A,C"
    assert cfg["data"]["threshold"] == "q3" and cfg["optim"]["seed"] == 7
    assert cfg["main"]["epochs"] == cfg["timing"]["epochs"] == 3 and cfg["finetune"]["epochs"] == 1
    assert cfg["data"]["max_windows"] == 6
    assert training_config(dict(unit("x", model="baseline"), train={}))["model"]["name"] == "baseline"


def test_proposed_unit_trains_and_ignores_its_test_part(one_recording, tmp_path):
    ds, path = one_recording
    a = cell.execute(tiny(path))
    assert a["ok"], a.get("traceback")
    m = a["metrics"]
    assert {"rmse", "pattern_rmse", "mu_rmse", "sigma_rmse"} <= set(m) and a["mask_source"] == "calibration"
    b = cell.execute(tiny(altered(ds, tmp_path / "t", "S01", 0.35)))
    assert b["ok"], b.get("traceback")
    assert b["state_digest"] == a["state_digest"] and b["metrics"]["rmse"] != m["rmse"]
