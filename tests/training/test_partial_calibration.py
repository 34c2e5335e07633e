"""A calibration part holding less than one complete gait cycle (UCI 8A's first 30 %): by default
(finetune.min_cycles = 1) step 3 is skipped and the offline model kept; with min_cycles = 0 it
fine-tunes on what there is. Either way training goes on, records what it did, and learns nothing
from the target's data after the calibration part."""
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.data.labels import gait_labels  # noqa: E402
from gaitcast.data.recording import Recording  # noqa: E402
from gaitcast.errors import ConfigError, DataError  # noqa: E402
from gaitcast.training.pipeline import head  # noqa: E402
from gaitcast.training.plan import plan  # noqa: E402
from gaitcast.training.run import train_pipeline  # noqa: E402

FRACTION = 0.13  # S03's first complete cycle ends at 2.01 s of 14 s: the first 1.82 s hold none


def parts(ds):
    train = [r for r in ds if r.subject != "S03"]
    rec = [r for r in ds if r.subject == "S03"][0]
    return train, rec


def test_the_calibration_part_has_no_complete_cycle(tiny_dataset):
    _, rec = parts(tiny_dataset)
    with pytest.raises(DataError, match="no gait cycles"):
        gait_labels(head(rec, FRACTION))


@pytest.mark.parametrize("model,labels", [("proposed", "angle only (no complete gait cycle)"),
                                          ("stcnn", "angle (windows outside complete cycles included)")])
def test_partial_cycle_calibration_trains_and_records_it(tmp_path, tiny_dataset, tiny_config, model, labels):
    train, rec = parts(tiny_dataset)
    cfg = tiny_config(model={"name": model}, finetune={"min_cycles": 0})
    run = train_pipeline(train, [head(rec, FRACTION)], cfg, out=tmp_path, progress=False)
    meta = json.loads((tmp_path / "run.json").read_text())
    ft = meta["steps"]["finetune"]
    assert ft["labels"] == labels and ft["windows"] >= 2 and ft["epochs_run"] == cfg["finetune"]["epochs"]
    assert meta["mask_source"] == "training-average"
    assert any("no complete gait cycle" in w for w in meta["warnings"])
    # normalisation from the calibration part; mask = the training subjects' average (as for k = 0)
    assert meta["target"] == "S03" and "S03" in meta["normalisation"]["subjects"]
    np.testing.assert_allclose(run.mask, np.mean([run.masks["S01"], run.masks["S02"]], axis=0))
    assert "S03" not in run.masks


def test_partial_cycle_calibration_does_not_see_the_rest_of_the_recording(tiny_dataset, tiny_config):
    train, rec = parts(tiny_dataset)
    n = int(round(rec.emg.shape[0] * FRACTION))
    m = int(round(rec.angle.size * FRACTION))
    emg, ang = rec.emg.copy(), rec.angle.copy()
    emg[n:] += np.random.default_rng(1).normal(0, 5 * emg.std(), emg[n:].shape)
    ang[m:] = ang[m:][::-1]
    other = Recording(emg, rec.emg_fs, ang, rec.angle_fs, rec.channels, rec.subject, rec.trial, rec.speed_kmh)
    cfg = tiny_config(finetune={"min_cycles": 0})
    a = train_pipeline(train, [head(rec, FRACTION)], cfg, progress=False)
    b = train_pipeline(train, [head(other, FRACTION)], cfg, progress=False)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k]), k
    np.testing.assert_array_equal(a.mean, b.mean)


def test_a_calibration_part_shorter_than_a_window_skips_step_3(tiny_dataset, tiny_config):
    train, rec = parts(tiny_dataset)
    cfg = tiny_config(model={"name": "stcnn"}, finetune={"min_cycles": 0})
    run = train_pipeline(train, [head(rec, 0.02)], cfg, progress=False)
    assert run.steps["finetune"] == {"skipped": True, "windows": 0}
    assert any("step 3 (fine-tuning) was skipped" in w for w in run.warnings)


@pytest.mark.parametrize("model", ["proposed", "stcnn"])
def test_by_default_no_complete_cycle_keeps_the_offline_model(tmp_path, tiny_dataset, tiny_config, model):
    train, rec = parts(tiny_dataset)
    cfg = tiny_config(model={"name": model})
    assert cfg["finetune"]["min_cycles"] == 1
    run = train_pipeline(train, [head(rec, FRACTION)], cfg, out=tmp_path, progress=False)
    assert run.steps["finetune"] == {"skipped": True, "cycles": 0, "min_cycles": 1}
    assert any("holds 0 complete gait cycle(s), fewer than finetune.min_cycles = 1" in w for w in run.warnings)
    offline = torch.load(tmp_path / "model_offline.pt", weights_only=True)
    for k, v in run.model.state_dict().items():
        assert torch.equal(v, offline[k]), k
    # the target's statistics still come from its calibration part
    assert "S03" in json.loads((tmp_path / "run.json").read_text())["normalisation"]["subjects"]
    planned = plan(train, [head(rec, FRACTION)], cfg)
    assert planned["steps"]["finetune"] == run.steps["finetune"]
    assert any("step 3 would be skipped" in w for w in planned["warnings"])


def test_min_cycles_counts_complete_cycles(tiny_dataset, tiny_config):
    train, rec = parts(tiny_dataset)
    calib = head(rec, 0.3)
    n = gait_labels(calib).n_cycles
    assert n >= 1
    enough = train_pipeline(train, [calib], tiny_config(finetune={"min_cycles": n}), progress=False)
    assert not enough.steps["finetune"].get("skipped") and enough.steps["finetune"]["epochs_run"] > 0
    short = tiny_config(finetune={"min_cycles": n + 1})
    assert plan(train, [calib], short)["steps"]["finetune"] == {"skipped": True, "cycles": n, "min_cycles": n + 1}


@pytest.mark.parametrize("bad", [-1, "two", 1.5])
def test_min_cycles_must_be_a_whole_number(tiny_config, bad):
    with pytest.raises(ConfigError, match="min_cycles"):
        tiny_config(finetune={"min_cycles": bad})
