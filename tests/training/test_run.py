"""train_pipeline end to end: run folder, load_run, predict, determinism, resume, bad input."""
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.data.recording import Recording  # noqa: E402
from gaitcast.errors import BundleError, ConfigError, DataError  # noqa: E402
from gaitcast.training import loop  # noqa: E402
from gaitcast.training.config import load_config  # noqa: E402
from gaitcast.training.loop import TrainingError  # noqa: E402
from gaitcast.training.predict import predict  # noqa: E402
from gaitcast.training.run import split_target, train_pipeline  # noqa: E402
from gaitcast.training.run_folder import load_run  # noqa: E402


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, tiny_dataset, tiny_config):
    cfg = tiny_config(model={"variant": "A,B,C"})   # the paper's pipeline: timing predictor, masks, filter
    tr, ca, te = split_target(tiny_dataset, "S03", cfg)
    out = tmp_path_factory.mktemp("run")
    run = train_pipeline(tr, ca, cfg, out=out, progress=False)
    return run, out, te


def test_run_folder_holds_everything_export_needs(finished_run):
    run, out, _ = finished_run
    for name in ("config.toml", "run.json", "model.pt", "model_offline.pt", "timing.pt", "filter.json",
                 "masks.npz", "metrics/timing.csv", "metrics/main.csv", "metrics/finetune.csv",
                 "checkpoints/main.pt"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "run.json").read_text())
    assert meta["channels"] == ["RF", "BF", "VL"] and meta["fs"] == 1000.0
    assert meta["window"]["length"] == 300 and meta["window"]["horizon"] == 50
    assert meta["target"] == "S03" and set(meta["steps"]) == {"timing", "main", "finetune"}
    header = (out / "metrics/main.csv").read_text().splitlines()[0].split(",")
    assert {"epoch", "train_loss", "val_loss", "lr", "L1_pattern", "L2_amplitude", "L3_activation"} <= set(header)


def test_load_run_and_predict_match_the_trained_run(finished_run):
    run, out, te = finished_run
    loaded = load_run(out)
    assert loaded.channels == run.channels and loaded.target == "S03"
    np.testing.assert_allclose(loaded.mean, run.mean)
    np.testing.assert_allclose(loaded.mask, run.mask)
    assert loaded.design.to_dict() == run.design.to_dict()
    a, b = predict(run, te[0]), predict(loaded, te[0])
    assert a["angle"].shape == a["starts"].shape and a["angle"].size > 10
    np.testing.assert_allclose(a["angle"], b["angle"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(a["angle"], a["mu"] * a["pattern"] + a["sigma"], rtol=1e-5, atol=1e-4)
    assert ((a["phase_start"] >= 0) & (a["phase_start"] < 1)).all()


def test_export_modules_give_the_contract_outputs(finished_run):
    run, _, te = finished_run
    timing, main = run.export_modules()
    x = torch.randn(1, 3, 300)
    assert timing(x).shape == (1, 2)
    g, amp = main(x)
    assert g.shape == (1, 1) and amp.shape == (1, 2)
    out = run.model.denormalise(run.model(x))
    torch.testing.assert_close(g[:, 0], out["pattern"])
    torch.testing.assert_close(amp[:, 0], out["mu"])


def test_same_seed_same_weights_and_resume_continues_exactly(tmp_path, tiny_dataset, tiny_config):
    cfg = tiny_config(model={"name": "stcnn"}, main={"epochs": 2})
    recs = list(tiny_dataset.select(subjects=["S01", "S02"]))
    a = train_pipeline(recs, [], cfg, out=tmp_path / "a", progress=False)
    b = train_pipeline(recs, [], cfg, out=tmp_path / "b", progress=False)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k]), k
    # interrupted after one epoch, then resumed to two: identical to the straight run
    cfg1 = tiny_config(model={"name": "stcnn"}, main={"epochs": 1})
    train_pipeline(recs, [], cfg1, out=tmp_path / "c", progress=False)
    c = train_pipeline(recs, [], cfg, out=tmp_path / "c", resume=True, progress=False)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, c.model.state_dict()[k]), k
    rows = (tmp_path / "c" / "metrics" / "main.csv").read_text().splitlines()
    assert len(rows) == 3  # header + one row per epoch, none repeated


def test_nan_loss_stops_with_message_and_keeps_last_checkpoint(tmp_path, tiny_dataset, tiny_config, monkeypatch):
    cfg = tiny_config(model={"name": "stcnn"}, main={"epochs": 3})
    recs = list(tiny_dataset.select(subjects=["S01", "S02"]))
    from gaitcast.training import steps

    real = steps.main_loss

    def poisoned(*args):
        fn = real(*args)
        calls = {"n": 0}

        def loss_fn(model, batch):
            loss, comps = fn(model, batch)
            if model.training:
                calls["n"] += 1
            return (loss * float("nan") if calls["n"] > 3 else loss), comps
        return loss_fn

    monkeypatch.setattr(steps, "main_loss", poisoned)
    with pytest.raises(TrainingError, match="loss became nan.*checkpoint.*Lower optim.lr"):
        train_pipeline(recs, [], cfg, out=tmp_path, progress=False)
    ck = torch.load(tmp_path / "checkpoints" / "main.pt", weights_only=False)
    assert ck["epoch"] == 0 and all(torch.isfinite(v).all() for v in ck["model"].values() if v.is_floating_point())


def flat_recording(subject="X1"):
    n = 8000
    rng = np.random.default_rng(0)
    return Recording(rng.standard_normal((n, 3)).astype(np.float32) * 0.1, 1000.0, np.full(n // 10, 5.0),
                     100.0, ("RF", "BF", "VL"), subject, "stand")


def test_data_without_gait_cycles_is_a_clear_error(tiny_config):
    with pytest.raises(DataError, match="no gait cycles"):
        train_pipeline([flat_recording()], [], tiny_config(), progress=False)


def test_too_few_subjects_for_a_target_split(tiny_dataset, tiny_config):
    one = tiny_dataset.select(subjects=["S01"])
    with pytest.raises(DataError, match="at least one other subject"):
        split_target(one, "S01", tiny_config())
    with pytest.raises(DataError, match="not in the data"):
        split_target(tiny_dataset, "S99", tiny_config())


def test_unknown_config_key_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown key main\.epoch;.*epochs"):
        load_config(overrides={"main": {"epoch": 3}})
    with pytest.raises(ConfigError, match=r"unknown table \[mian\]"):
        load_config(overrides={"mian": {"epochs": 3}})
    with pytest.raises(ConfigError, match="unknown switch"):
        load_config(overrides={"model": {"variant": "A,X"}})
    with pytest.raises(ConfigError, match="needs A"):
        load_config(overrides={"model": {"variant": "B,C,R"}})
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match=r"main\.angle_weight must be a finite number >= 0"):
            load_config(overrides={"main": {"angle_weight": bad}})


def test_channel_mismatch_between_recordings_and_with_the_model(finished_run, tiny_dataset, tiny_config):
    run, _, te = finished_run
    r = te[0]
    other = Recording(r.emg[:, :2], r.emg_fs, r.angle, r.angle_fs, ("RF", "BF"), r.subject, "two")
    with pytest.raises(DataError, match="trained on"):
        predict(run, other)
    with pytest.raises(DataError, match="same channels"):
        train_pipeline([tiny_dataset[0], other], [], tiny_config(), progress=False)


def test_load_run_of_an_unfinished_folder(tmp_path):
    with pytest.raises(BundleError, match="not a finished run folder"):
        load_run(tmp_path)


def test_config_file_merges_and_is_checked(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('[main]\nepochs = 7\n[model]\nname = "lstm"\n')
    cfg = load_config(good, overrides={"main": {"patience": "3"}})
    assert cfg["main"]["epochs"] == 7 and cfg["main"]["patience"] == 3 and cfg["model"]["name"] == "lstm"
    assert cfg["optim"]["lr"] == 0.0025  # untouched defaults stay the paper's
    bad = tmp_path / "bad.toml"
    bad.write_text("[optim]\nlearning_rate = 0.1\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*unknown key optim\.learning_rate"):
        load_config(bad)
    with pytest.raises(ConfigError, match="main.epochs: expected int"):
        load_config(overrides={"main": {"epochs": "many"}})
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")


def test_split_target_one_recording_tests_only_after_the_calibration_part(tiny_dataset, tiny_config):
    cfg = tiny_config()
    tr, ca, te = split_target(tiny_dataset, "S03", cfg)
    rec = [r for r in tiny_dataset if r.subject == "S03"][0]
    L, _, H = (300, 50, 50)
    assert len(ca) == 1 and len(te) == 1 and all(r.subject != "S03" for r in tr)
    src = te[0].meta["split_source"]
    assert src["start"] == ca[0].emg.shape[0] + L + H and src["end"] == rec.emg.shape[0]
    np.testing.assert_array_equal(te[0].emg, rec.emg[src["start"]:])
    with pytest.raises(ConfigError):
        split_target(tiny_dataset, "S03", tiny_config(finetune={"calib_fraction": 1.5}))
    with pytest.raises(DataError, match="no test window is left"):
        split_target(tiny_dataset, "S03", tiny_config(finetune={"calib_fraction": 0.97}))
