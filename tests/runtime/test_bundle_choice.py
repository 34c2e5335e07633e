"""Bundle precision chosen by measurement: the choice rule on given figures, and `gaitcast export
--quantize auto` / `gaitcast bundle choose` end to end (manifest record, the runtime reading it)."""
import json

import numpy as np
import pytest

from gaitcast.bundle.choice import choose
from gaitcast.errors import ConfigError


def fig(p50, cost, p99=None):
    """A candidate's figures: CPU-time p50/p99 (what the choice ranks by); wall-clock ones made
    to disagree, so a rule that ranked by them would fail."""
    p99 = p99 if p99 is not None else 2 * p50
    return {"hop_cpu_p50_ms": p50, "hop_cpu_p99_ms": p99, "hop_p50_ms": 10 - p50, "hop_p99_ms": 20 - p99,
            "rmse_vs_fp32_deg": cost}


def test_choose_keeps_the_fastest_within_the_budget():
    c = choose({"none": fig(2.4, 0.0), "w8": fig(1.6, 0.01), "int8": fig(0.9, 0.05)}, 0.1)
    assert c["chosen"] == "int8" and all(v["within_budget"] for v in c["candidates"].values())
    # int8 over the budget: w8 is the fastest left, and the reason names what was faster but out
    c = choose({"none": fig(2.4, 0.0), "w8": fig(1.6, 0.01), "int8": fig(0.9, 0.3)}, 0.1)
    assert c["chosen"] == "w8" and not c["candidates"]["int8"]["within_budget"]
    assert "int8 (0.900 ms, 0.300 deg)" in c["reason"] and c["budget_rmse_deg"] == 0.1
    # a budget of 0 leaves only float32; equal p50s go to the lower p99
    assert choose({"none": fig(2.4, 0.0), "w8": fig(1.6, 0.01)}, 0.0)["chosen"] == "none"
    assert choose({"w8": fig(1.0, 0.01, p99=1.4), "int8": fig(1.0, 0.02, p99=1.2)}, 0.1)["chosen"] == "int8"


def test_choose_refuses_when_nothing_fits_and_says_why():
    with pytest.raises(ConfigError, match=r"no candidate is within the accuracy budget of 0.01 deg.*w8 0.050 deg, "
                                          r"int8 0.300 deg.*--budget"):
        choose({"w8": fig(1.6, 0.05), "int8": fig(0.9, 0.3)}, 0.01)
    with pytest.raises(ConfigError, match="budget must be a finite number of degrees >= 0"):
        choose({"none": fig(2.0, 0.0)}, -1)


torch = pytest.importorskip("torch")
from gaitcast.cli import main  # noqa: E402
from test_export_run import run_and_data  # noqa: E402,F401  (the small trained run and its data)


def test_export_auto_records_the_choice_and_the_runtime_reads_it(run_and_data, tmp_path, capsys):
    from gaitcast.runtime import Runtime

    run, ds, _ = run_and_data
    b = tmp_path / "auto"
    assert main(["export", "--run", str(run), "--out", str(b), "--data", str(ds), "--quantize", "auto",
                 "--choose-hops", "100"]) == 0
    out = capsys.readouterr().out
    man = json.loads((b / "manifest.json").read_text())
    pc = man["precision_choice"]
    assert set(pc["candidates"]) == {"none", "w8", "w8c", "int8"} and pc["budget_rmse_deg"] == 0.1
    for k, f in pc["candidates"].items():
        assert f["hops"] == 100 and f["hop_p50_ms"] > 0 and f["within_budget"] == (f["rmse_vs_fp32_deg"] <= 0.1)
    assert pc["candidates"]["none"]["rmse_vs_fp32_deg"] == 0.0
    # the choice is the rule applied to the recorded figures, and the models are the chosen ones
    assert pc["chosen"] == choose({k: {x: f[x] for x in ("hop_cpu_p50_ms", "hop_cpu_p99_ms", "rmse_vs_fp32_deg")}
                                   for k, f in pc["candidates"].items()}, 0.1)["chosen"]
    assert (man["quantization"] or {"kind": "none"})["kind"] == pc["chosen"]
    assert pc["machine"]["model"] and "qnbit_gemm" in pc["machine"]["mlas_kernels"] and "chosen:" in out
    rt = Runtime(b)
    assert rt.precision == pc["chosen"] and rt.precision_measured

    # a manifest whose choice disagrees with its models is refused by the runtime's loader
    man["precision_choice"]["chosen"] = "int8" if pc["chosen"] != "int8" else "w8"
    (b / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(Exception, match=r"precision_choice.chosen.*quantization.kind"):
        Runtime(b)


def test_export_auto_with_a_budget_nothing_meets_refuses(run_and_data, tmp_path, capsys):
    run, ds, _ = run_and_data
    assert main(["export", "--run", str(run), "--out", str(tmp_path / "b"), "--data", str(ds), "--quantize", "auto",
                 "--budget", "0", "--candidates", "w8,int8", "--choose-hops", "50"]) == 2
    err = capsys.readouterr().err
    assert "no candidate is within the accuracy budget of 0 deg" in err and "w8 0." in err and "int8 0." in err
    assert not (tmp_path / "b").exists()
    assert main(["export", "--run", str(run), "--out", str(tmp_path / "b"), "--quantize", "auto"]) == 2
    assert "--quantize auto measures each precision's accuracy cost" in capsys.readouterr().err
    assert main(["export", "--run", str(run), "--out", str(tmp_path / "b"), "--budget", "0.2"]) == 2
    assert "only apply to --quantize auto" in capsys.readouterr().err


def test_bundle_choose_on_the_target_from_exported_candidates(run_and_data, tmp_path, capsys):
    from gaitcast.runtime import Runtime

    run, ds, _ = run_and_data
    cands = []
    for k in ("none", "w8", "int8"):
        cands.append(str(tmp_path / k))
        assert main(["export", "--run", str(run), "--out", cands[-1], "--quantize", k]) == 0
    out = tmp_path / "chosen"
    assert main(["bundle", "choose", *cands, "--data", str(ds), "--out", str(out), "--hops", "50",
                 "--budget", "1e9"]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert man["precision_choice"]["budget_rmse_deg"] == 1e9
    assert Runtime(out).precision == man["precision_choice"]["chosen"]
    capsys.readouterr()
    assert main(["bundle", "choose", cands[1], cands[2], "--data", str(ds), "--out", str(tmp_path / "x")]) == 2
    assert "float32 bundle is the accuracy reference" in capsys.readouterr().err


def test_w8c_bundle_cpp_matches_onnxruntime_and_stays_within_the_budget_of_float32(run_and_data, tmp_path, capsys):
    """w8c (heads as DynamicQuantizeMatMul, int8 per output channel) against the float32 bundle: the
    C++ runtime and onnxruntime from Python agree on it, and its raw angle's RMSE vs float32 is
    inside the default budget (0.1 deg) over the test recording."""
    import onnx

    from gaitcast.bundle.choice import DEFAULT_BUDGET_DEG
    from gaitcast.data.loaders import load_dataset
    from gaitcast.predict import offline_predict, onnx_functions, runtime_predict

    run, ds, _ = run_and_data
    b32, b = tmp_path / "f32", tmp_path / "w8c"
    assert main(["export", "--run", str(run), "--out", str(b32)]) == 0
    assert main(["export", "--run", str(run), "--out", str(b), "--data", str(ds), "--quantize", "w8c"]) == 0
    capsys.readouterr()
    man = json.loads((b / "manifest.json").read_text())
    assert man["quantization"]["kind"] == "w8c" and "DynamicQuantizeMatMul" in man["quantization"]["scheme"]
    for name in ("model.onnx", "timing.onnx"):
        ops = [n.op_type for n in onnx.load(str(b / name)).graph.node]
        assert "DynamicQuantizeMatMul" in ops and "MatMulNBits" not in ops, name
        assert "MatMul" in ops  # the encoders stay float32
    raw = load_dataset(ds).recordings[0].emg
    cpp = runtime_predict(b, raw, block_sizes="random")
    py = offline_predict(man, raw, *onnx_functions(b))
    np.testing.assert_array_equal(cpp["sample_index"], py["sample_index"])
    assert np.max(np.abs(cpp["raw_angle_deg"] - py["raw_angle_deg"])) <= 1e-3
    f32 = runtime_predict(b32, raw)["raw_angle_deg"]
    dev = runtime_predict(b, raw)["raw_angle_deg"] - f32
    assert np.sqrt(np.mean(dev ** 2)) <= DEFAULT_BUDGET_DEG
    assert man["quantization"]["accuracy"]["angle_dev_vs_fp32_max_deg"] <= np.abs(dev).max() + 1e-6
