"""The evaluation grid's entry point into training."""
import numpy as np
import pytest

pytest.importorskip("torch")
from gaitcast.errors import ConfigError  # noqa: E402
from gaitcast.training.api import config_for_cell, fit_for_evaluation  # noqa: E402


def test_config_for_cell_maps_grid_keys():
    cfg = config_for_cell({"model": "baseline", "variant": "-", "threshold": "-", "seed": 4, "epochs": 3,
                           "window_s": 0.5, "train": {"optim.batch_size": 64}})
    assert cfg["model"]["name"] == "stcnn" and cfg["optim"]["seed"] == 4 and cfg["main"]["epochs"] == 3
    assert cfg["data"]["window_s"] == 0.5 and cfg["optim"]["batch_size"] == 64
    cfg = config_for_cell({"model": "proposed", "variant": "AC", "threshold": "q3"})
    assert cfg["model"]["variant"] == "A,C" and cfg["data"]["threshold"] == "q3"
    with pytest.raises(ConfigError):
        config_for_cell({"model": "proposed", "train": {"main.nope": 1}})


def test_fit_for_evaluation_trains_and_predicts_per_window(tiny_dataset, tiny_tables, tmp_path):
    from types import SimpleNamespace

    from gaitcast.training.run import split_target

    train = [r for r in tiny_dataset if r.subject != "S03"]
    test = [r for r in tiny_dataset if r.subject == "S03"]
    avg_mask = np.full((100, 3), 0.5)
    task = SimpleNamespace(train=train, calib=[], target_mask=avg_mask, mask_source="training-average",
                           work_dir=tmp_path, log=lambda m: None,
                           config={"model": "proposed", "variant": "ABC", "threshold": "mean", "seed": 0,
                                   "epochs": 1, "window_s": 0.3, "train": {t: v for t, v in tiny_tables.items()
                                                                           if t != "main"}})
    fitted = fit_for_evaluation(task)
    starts = np.arange(0, 3000, 100)
    out = fitted.predict(test[0], starts)
    assert set(out) == {"angle", "pattern", "mu", "sigma"}
    assert all(v.shape == starts.shape and np.isfinite(v).all() for v in out.values())
    np.testing.assert_allclose(fitted.run.mask, avg_mask)  # k = 0: the grid's mask is used
    assert fitted.state()["steps"]["main"]["epochs_run"] == 1
    del split_target
