"""`gaitcast export --run` on a run folder written by the training side (weights random, saved with
gaitcast.training.run_folder.save_run), then `gaitcast predict` with the three engines."""
import csv

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gaitcast.cli import main  # noqa: E402
from runtimehelpers import SMALL, SMALL_CHANNELS  # noqa: E402


@pytest.fixture(scope="module")
def run_and_data(tmp_path_factory, synth_recording):
    from gaitcast import dsp
    from gaitcast.data.masks import subject_mask
    from gaitcast.data.native import save_dataset
    from gaitcast.data.recording import Dataset
    from gaitcast.data.windows import WindowSpec
    from gaitcast.training.config import defaults
    from gaitcast.training.models import build_model
    from gaitcast.training.models.timing import TimingPredictor
    from gaitcast.training.run_folder import TrainedRun, save_run

    root = tmp_path_factory.mktemp("run")
    torch.manual_seed(4)
    cfg = defaults()
    cfg["data"].update(window_s=SMALL["L"] / SMALL["fs"], stride_s=0.05, horizon_s=0.05)
    cfg["model"].update(name="proposed", variant="A,B,C")
    C, L = SMALL["C"], SMALL["L"]
    model = build_model("proposed", C, L, "A,B,C").eval()
    with torch.no_grad():
        model.target_mean.copy_(torch.tensor([0.5, 30.0, 20.0]))
        model.target_std.copy_(torch.tensor([3.0, 40.0, 30.0]))
    design = dsp.design_chain(SMALL["fs"], band=(20.0, 170.0), order=4, notch_hz=50.0)
    mean, std = dsp.calibrate(synth_recording.emg, design)
    mask = subject_mask([synth_recording], bins=100, design=design)
    run = TrainedRun(cfg, SMALL_CHANNELS, SMALL["fs"], WindowSpec(L / SMALL["fs"], 0.05, 0.05), design,
                     {"S1": (mean, std)}, {"S1": mask}, model, TimingPredictor(C, L).eval(), target="S1", mask=mask)
    save_run(run, root / "run", data_fingerprint="synthetic-seed-3")
    ds = save_dataset(Dataset([synth_recording]), root / "data")
    return root / "run", ds, root


def read(path):
    rows = list(csv.reader(open(path)))
    return rows[0], np.array(rows[1:], float)


def test_export_run_then_predict_with_every_engine(run_and_data, capsys):
    run, ds, root = run_and_data
    b = root / "bundle"
    assert main(["export", "--run", str(run), "--out", str(b), "--data", str(ds), "--max-angle", "150"]) == 0
    out = capsys.readouterr().out
    assert "wrote" in out and "model_real_max_abs" in out
    import json

    man = json.loads((b / "manifest.json").read_text())
    assert man["provenance"]["data_fingerprint"] == "synthetic-seed-3" and man["safety"]["max_angle_deg"] == 150.0
    # float32: ONNX Runtime's weight prepacking off (faster batch-1 heads, docs/bundle.md "Speed")
    assert man["models"]["model"]["prepack_weights"] is False and man["models"]["timing"]["prepack_weights"] is False
    assert man["channels"] == list(SMALL_CHANNELS) and man["window"]["length"] == SMALL["L"]
    res = {}
    for engine, extra in [("torch", []), ("onnx", []), ("cpp", ["--block", "random"])]:
        p = root / f"{engine}.csv"
        assert main(["predict", "--bundle", str(b), "--data", str(ds), "--engine", engine, "--out", str(p), *extra]) == 0
        res[engine] = read(p)
    header, t = res["torch"]
    assert header == ["sample_index", "angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end", "flags"]
    for engine in ("onnx", "cpp"):
        g = res[engine][1]
        np.testing.assert_array_equal(g[:, 0], t[:, 0])
        assert np.max(np.abs(g[:, 1] - t[:, 1])) <= 1e-3, engine
        np.testing.assert_array_equal(g[:, 7], t[:, 7])
    assert main(["export", "--run", str(run), "--out", str(b)]) == 2  # exists, no --force
    assert "pass --force" in capsys.readouterr().err


def test_export_int8_bundle_runs_and_records_its_deviation(run_and_data, capsys):
    run, ds, root = run_and_data
    import json

    from gaitcast.data.loaders import load_dataset
    from gaitcast.training.export import export_run
    from gaitcast.predict import runtime_predict

    parity = export_run(run, root / "int8", int8=True)
    assert parity["int8"]["scheme"].startswith("int8") and parity["int8"]["model_random_max_abs_vs_torch"] > 0
    man = json.loads((root / "int8" / "manifest.json").read_text())
    assert man["quantization"]["kind"] == "int8" and man["quantization"]["scheme"].startswith("int8")
    raw = load_dataset(ds).recordings[0].emg
    assert len(runtime_predict(root / "int8", raw)["angle_deg"]) > 100
    # the old flag still works, says what it is, and refuses a contradiction
    assert main(["export", "--run", str(run), "--out", str(root / "int8cli"), "--int8"]) == 0
    assert "--quantize int8" in capsys.readouterr().err
    assert json.loads((root / "int8cli" / "manifest.json").read_text())["quantization"]["kind"] == "int8"
    assert main(["export", "--run", str(run), "--out", str(root / "x"), "--int8", "--quantize", "w8"]) == 2
    assert "two schemes" in capsys.readouterr().err


# Documented in docs/bundle.md ("Quantised bundles"): a w8 bundle's raw angle stays within this of
# the float32 bundle's at every prediction of the test recording (random-weight test network).
W8_ANGLE_TOL_DEG = 0.5


def test_export_w8_bundle_cpp_matches_onnxruntime_and_stays_near_float32(run_and_data, capsys):
    run, ds, root = run_and_data
    import json

    import onnx

    from gaitcast.data.loaders import load_dataset
    from gaitcast.predict import offline_predict, onnx_functions, runtime_predict

    b = root / "w8"
    assert main(["export", "--run", str(run), "--out", str(b), "--data", str(ds), "--quantize", "w8"]) == 0
    assert "dRMSE" in capsys.readouterr().out
    man = json.loads((b / "manifest.json").read_text())
    q = man["quantization"]
    assert q["kind"] == "w8" and "MatMulNBits" in q["scheme"]
    assert man["models"]["model"]["prepack_weights"] is True  # MatMulNBits runs from its prepacked layout
    acc = q["accuracy"]
    assert acc["predictions"] > 100 and np.isfinite(acc["delta_rmse_deg"])
    assert acc["angle_dev_vs_fp32_max_deg"] <= W8_ANGLE_TOL_DEG
    for name in ("model.onnx", "timing.onnx"):
        ops = [n.op_type for n in onnx.load(str(b / name)).graph.node]
        assert "MatMulNBits" in ops, name  # the heads' first layers
        assert ops.count("Gemm") >= 1  # small layers stay float32
    raw = load_dataset(ds).recordings[0].emg
    cpp = runtime_predict(b, raw, block_sizes="random")
    py = offline_predict(man, raw, *onnx_functions(b))
    np.testing.assert_array_equal(cpp["sample_index"], py["sample_index"])
    assert np.max(np.abs(cpp["raw_angle_deg"] - py["raw_angle_deg"])) <= 1e-3


def test_export_refuses_an_unknown_quantisation(run_and_data):
    run, _, root = run_and_data
    from gaitcast.errors import ConfigError
    from gaitcast.training.export import export_run

    with pytest.raises(ConfigError, match="unknown quantisation 'w4'"):
        export_run(run, root / "w4", quantize="w4")


def test_export_of_a_non_run_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["export", "--run", str(tmp_path), "--out", str(tmp_path / "b")]) == 2
    assert "not a finished run folder" in capsys.readouterr().err
