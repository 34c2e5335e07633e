"""Online calibration: statistics from the rest recording, a new bundle with provenance that the
runtime loads, and Step 3 fine-tuning of a (tiny) trained run on the labelled walk."""
import json

import numpy as np
import pytest

from session_fixtures import BUNDLE, bundle_recording, need_runtime, save_recording
from gaitcast.cli import main


def test_stats_only_calibration_writes_a_loadable_bundle(tmp_path, capsys):
    need_runtime()
    from gaitcast import dsp
    from gaitcast.runtime import Runtime

    rec = bundle_recording(repeats=2)
    data = save_recording(rec, tmp_path / "data")
    out = tmp_path / "calibrated"
    rc = main(["calibrate", "--bundle", str(BUNDLE), "--source", f"replay:{data}?speed=max",
               "--out", str(out), "--rest-s", "2", "--walk-s", "1", "--no-finetune"])
    assert rc == 0, capsys.readouterr().err
    man = json.loads((out / "manifest.json").read_text())
    orig = json.loads((BUNDLE / "manifest.json").read_text())
    mean, std = dsp.calibrate(rec.emg[:1000], dsp.ChainDesign.from_dict(orig["filter"]), settle_s=0.5)
    np.testing.assert_allclose(man["calibration"]["mean"], mean, rtol=1e-9)
    np.testing.assert_allclose(man["calibration"]["std"], std, rtol=1e-9)
    prov = man["provenance"]["calibration"]
    assert prov["from_bundle"] == str(BUNDLE.resolve()) and prov["rest_samples"] == 1000
    assert prov["from_models_sha256"]["model"] == orig["models"]["model"]["sha256"]
    assert prov["finetune"] is None
    assert man["models"] == orig["models"]          # the models themselves are unchanged
    rt = Runtime(out)                               # the runtime accepts it (schema, hashes)
    assert len(rt.process(rec.emg[:300])) > 0


def test_calibration_refuses_a_source_that_does_not_match(tmp_path, capsys):
    need_runtime()
    data = save_recording(bundle_recording(channels=("RF", "VL")), tmp_path / "data")
    rc = main(["calibrate", "--bundle", str(BUNDLE), "--source", f"replay:{data}?speed=max",
               "--out", str(tmp_path / "x"), "--no-finetune"])
    assert rc == 2 and "channels" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_finetune_needs_the_run(tmp_path, capsys):
    need_runtime()
    data = save_recording(bundle_recording(repeats=2), tmp_path / "data")
    rc = main(["calibrate", "--bundle", str(BUNDLE), "--source", f"replay:{data}?speed=max",
               "--out", str(tmp_path / "x"), "--rest-s", "2", "--walk-s", "1"])
    assert rc == 2 and "--run RUN" in capsys.readouterr().err


def test_finetune_calibration_of_a_trained_run(tmp_path):
    """A tiny run trained on two synthetic subjects is calibrated to a third: Step 3 runs on the
    walk, and the new bundle carries the fine-tuned models, the new statistics and provenance."""
    need_runtime()
    pytest.importorskip("torch")
    from gaitcast.data import save_dataset, synth
    from gaitcast.data.recording import Dataset
    from gaitcast.training.export import export_run
    from gaitcast.apps.calibrate import calibrate_bundle
    from gaitcast.online.sources import ReplaySource
    from gaitcast.runtime import Runtime
    from gaitcast.training.config import load_config
    from gaitcast.training.run import train_pipeline

    ds = synth.generate(subjects=3, speeds=(3.0,), trials=1, duration_s=16, seed=1,
                        channels=("RF", "VL", "BF", "ST"), emg_fs=500.0)
    train = [r for r in ds if r.subject != "S03"]
    cfg = load_config(overrides={"data": {"max_windows": 24, "window_s": 0.4}, "optim": {"threads": 1},
                                 "timing": {"epochs": 1}, "main": {"epochs": 1}})
    train_pipeline(train, [], cfg, out=tmp_path / "run", progress=False)
    export_run(tmp_path / "run", tmp_path / "bundle")
    target = [r for r in ds if r.subject == "S03"][0]
    prov = calibrate_bundle(tmp_path / "bundle", ReplaySource(target, speed=float("inf")),
                            tmp_path / "calibrated", rest_s=4, walk_s=8, epochs=1, progress=lambda m: None)
    man = json.loads((tmp_path / "calibrated" / "manifest.json").read_text())
    old = json.loads((tmp_path / "bundle" / "manifest.json").read_text())
    assert prov["finetune"]["epochs_run"] == 1 and prov["finetune"]["windows"] > 0
    assert man["provenance"]["calibration"]["from_bundle"] == str((tmp_path / "bundle").resolve())
    assert man["models"]["model"]["sha256"] != old["models"]["model"]["sha256"]   # fine-tuned
    np.testing.assert_allclose(man["calibration"]["mean"], prov["mean"])
    rt = Runtime(tmp_path / "calibrated")
    assert len(rt.process(target.emg[:1000])) > 0


def test_calibration_from_lsl_with_angle_labels_from_a_second_stream(tmp_path):
    """lsl-replay --with-angle publishes NAME and NAME-angle; calibration aligns the angle on LSL
    timestamps, so the labels it derives match the recording's angle at the walk's samples."""
    import threading

    need_runtime()
    from gaitcast.apps import calibrate as C
    from gaitcast.online.labels import LslAngleLabels
    from gaitcast.online.lsl_outlet import LslReplay
    from gaitcast.online.sources.lsl import LslSource

    rec = bundle_recording(repeats=2)
    pub = LslReplay(rec, "gc-calib-test", speed=2.0, with_angle=True)
    src = LslSource("gc-calib-test", resolve_timeout_s=10)
    labels = LslAngleLabels("gc-calib-test-angle", timeout_s=10)
    got = {}
    real_labels = labels.__call__

    def spy(first, n, stamps):
        got["first"], got["n"] = first, n
        got["angle"], got["fs"] = real_labels(first, n, stamps)
        return got["angle"], got["fs"]

    th = threading.Thread(target=lambda: (pub.wait_for_consumers(10), pub.run()), daemon=True)
    th.start()
    try:
        C.calibrate_bundle(BUNDLE, src, tmp_path / "cal", rest_s=1.0, walk_s=1.5, labels=spy,
                           finetune=False, progress=lambda m: None)
    finally:
        pub.stop()
        th.join(5)
        src.close()
    assert got["n"] == 750 and got["fs"] is None and got["angle"].size == 750   # on the EMG timeline
    t = (got["first"] + np.arange(got["n"])) / 500.0
    want = np.interp(t, np.arange(rec.angle.size) / rec.angle_fs, rec.angle)
    # lsl-replay stamps every sample with its time on the recording's timeline, so the two
    # streams align to float rounding however late the pushes were (a busy machine delayed them
    # by up to a block when they were stamped on push: errors up to 4.9 deg at 2x speed).
    err = np.abs(got["angle"] - want)
    assert np.max(err) < 1e-3, (np.mean(err), np.max(err))
