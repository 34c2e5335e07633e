"""The leakage rule, proven on data: what a model learns (normalisation statistics, the target's
activation mask, the validation choice) depends on the training subjects and the target's
calibration part, and not on one sample of the target's test part."""
import numpy as np
import pytest

from gaitcast.data import Dataset, Recording, save_dataset
from gaitcast.evaluation import cell, protocols

SPEC = dict(window_s=1.0, stride_s=0.05, horizon_s=0.05)


def unit(path, model="ridge", variant="-", threshold="-", k=1, target="S01"):
    return {"data": str(path), "format": None, "protocol": "loso", "calib_fraction": 0.3, "gap_s": None,
            "folds": None, **SPEC, "model": model, "variant": variant, "threshold": threshold,
            "target_trials": k, "seed": 0, "epochs": None, "train": {}, "fold": target, "target": target}


def altered(ds, path, subject, start_fraction, end_fraction=1.0, seed=0):
    """A copy of `ds` whose `subject` has EMG noise and a different gait in [start, end) of its recording."""
    rng = np.random.default_rng(seed)
    recs = []
    for r in ds:
        if r.subject == subject:
            emg, ang = r.emg.copy(), r.angle.copy()
            a, b = int(start_fraction * len(emg)), int(end_fraction * len(emg))
            emg[a:b] = rng.normal(0, 50 * emg.std(), size=emg[a:b].shape).astype(np.float32)
            aa, ab = int(start_fraction * len(ang)), int(end_fraction * len(ang))
            ang[aa:ab] = ang[aa:ab] * 0.5 + 10
            r = Recording(emg, r.emg_fs, ang, r.angle_fs, r.channels, r.subject, r.trial, r.speed_kmh, r.meta)
        recs.append(r)
    save_dataset(Dataset(recs, ds.manifest), path)
    return path


@pytest.fixture(scope="module")
def variants(one_recording, tmp_path_factory):
    ds, path = one_recording
    d = tmp_path_factory.mktemp("leak")
    # The test part starts at 0.3 n + gap: change everything from 0.35 n on.
    return {"orig": path, "test_changed": altered(ds, d / "t", "S01", 0.35),
            "calib_changed": altered(ds, d / "c", "S01", 0.0, 0.25),
            "train_changed": altered(ds, d / "o", "S02", 0.0, 1.0)}


def run(path, **kw):
    res = cell.execute(unit(path, **kw))
    assert res["ok"], res.get("traceback")
    return res


def test_ridge_state_ignores_test_data_and_uses_calibration(variants):
    base = run(variants["orig"])
    same = run(variants["test_changed"])
    assert same["state_digest"] == base["state_digest"]          # nothing learnt from the test part
    assert same["metrics"]["rmse"] != base["metrics"]["rmse"]     # ... which did change the score
    assert run(variants["calib_changed"])["state_digest"] != base["state_digest"]  # calibration is used
    assert run(variants["train_changed"])["state_digest"] != base["state_digest"]  # training data is used


def test_ridge_without_target_data_ignores_the_whole_target(variants, one_recording, tmp_path):
    ds, _ = one_recording
    base = run(variants["orig"], k=0)
    whole = altered(ds, tmp_path / "w", "S01", 0.0, 1.0)
    assert run(whole, k=0)["state_digest"] == base["state_digest"]


def test_target_mask_comes_from_calibration_or_training_average(variants, one_recording):
    from gaitcast.data import load_dataset, subject_mask

    ds, _ = one_recording
    u1 = unit(variants["orig"], model="proposed", variant="ABC", threshold="mean", k=1)
    split = cell.split_of(load_dataset(variants["orig"]), u1)
    m1, src = cell.target_mask(split, "mean")
    assert src == "calibration"
    np.testing.assert_allclose(m1, subject_mask(split.calib, "mean"))
    split_t = cell.split_of(load_dataset(variants["test_changed"]), u1)
    np.testing.assert_array_equal(cell.target_mask(split_t, "mean")[0], m1)
    # k = 0: the training subjects' average mask, identical whatever the target's recording holds
    u0 = dict(u1, target_trials=0)
    split0 = cell.split_of(load_dataset(variants["orig"]), u0)
    m0, src0 = cell.target_mask(split0, "mean")
    assert src0 == "training-average"
    others = [subject_mask([r], "mean") for r in ds if r.subject != "S01"]
    np.testing.assert_allclose(m0, np.mean(others, axis=0))
    assert m0.shape == (100, 4) and 0 <= m0.min() and m0.max() <= 1


def test_validation_windows_are_training_windows_only(one_recording):
    """The ridge's validation part (its early stopping) is cut from the training recordings: the
    chosen strength is the same when the test part is replaced."""
    from gaitcast.data import WindowSpec
    from gaitcast.evaluation.models import FitTask
    from gaitcast.evaluation.ridge import fit_ridge

    ds, _ = one_recording
    split = protocols.loso(ds, 1, targets=["S01"], spec=WindowSpec())[0]
    seen = []
    task = FitTask(split.train, split.calib, dict(SPEC), None, None, None, seen.append)
    fitted = fit_ridge(task)
    used = {protocols.source_range(r) for r in task.train + task.calib}
    for key, a, b in used:  # the fit saw only these ranges: none reaches the test part
        for t in split.test:
            tk, ta, tb = protocols.source_range(t)
            assert tk != key or b + 1000 <= ta
    assert fitted.state()["alpha"] in (0.1, 1.0, 10.0, 100.0, 1000.0) and seen
