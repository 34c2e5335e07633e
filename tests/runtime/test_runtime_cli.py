"""`gaitcast predict` and `gaitcast bench runtime` from the command line."""
import csv
import json

import numpy as np
import pytest

from gaitcast.cli import main
from runtimehelpers import DATA, fixture_recording, read_expected


def native(tmp_path, channels=("RF", "VL", "BF")):
    from gaitcast.data.native import save_dataset
    from gaitcast.data.recording import Dataset, Recording

    raw = fixture_recording()
    rec = Recording(emg=raw, emg_fs=500.0, angle=np.zeros(150), angle_fs=50.0, channels=channels,
                    subject="S1", trial="T1")
    return save_dataset(Dataset([rec]), tmp_path / "ds")


@pytest.mark.parametrize("engine, extra", [("cpp", ["--block", "random"]), ("cpp", ["--block", "7"]), ("onnx", [])])
def test_predict_writes_the_documented_columns(tmp_path, capsys, engine, extra):
    ds = native(tmp_path)
    out = tmp_path / "preds.csv"
    rc = main(["predict", "--bundle", str(DATA / "decoupled"), "--data", str(ds), "--engine", engine,
               "--out", str(out), *extra])
    assert rc == 0
    assert "57 predictions" in capsys.readouterr().out
    rows = list(csv.reader(open(out)))
    assert rows[0] == ["sample_index", "angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end", "flags"]
    got = np.array(rows[1:], float)
    exp = read_expected("decoupled")
    np.testing.assert_array_equal(got[:, 0], exp["sample_index"])
    np.testing.assert_allclose(got[:, 1], exp["angle_deg"], atol=1e-4)
    np.testing.assert_array_equal(got[:, 7], exp["flags"])


def test_predict_channel_mismatch_is_a_clear_error(tmp_path, capsys):
    ds = native(tmp_path, channels=("RF", "VL", "TA"))
    rc = main(["predict", "--bundle", str(DATA / "decoupled"), "--data", str(ds), "--out", str(tmp_path / "p.csv")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "the bundle needs ['RF', 'VL', 'BF']" in err and "missing ['BF']" in err
    rc = main(["predict", "--bundle", str(tmp_path / "nothing"), "--data", str(ds), "--out", str(tmp_path / "p.csv")])
    assert rc == 2 and "manifest.json is missing" in capsys.readouterr().err
    rc = main(["predict", "--bundle", str(DATA / "decoupled"), "--data", str(native(tmp_path / "b")),
               "--block", "0", "--out", str(tmp_path / "p.csv")])
    assert rc == 2 and "--block must be >= 1" in capsys.readouterr().err


def test_bench_runtime_prints_stages_percentiles_and_ratios(tmp_path, capsys):
    pytest.importorskip("torch")
    j = tmp_path / "bench.json"
    rc = main(["bench", "runtime", "--hops", "300", "--ref-hops", "20", "--channels", "4", "--fs", "400",
               "--json", str(j)])
    assert rc == 0
    out = capsys.readouterr().out
    for stage in ("filter", "timing", "masking", "model", "safety", "total"):
        assert f"\n{stage}" in out
    assert "PyTorch eager" in out and "onnxruntime from Python" in out and "x faster" in out
    fig = json.loads(j.read_text())
    for k in ("hop_p50_ms", "hop_p99_ms", "hop_max_ms", "torch_hop_p50_ms", "speedup_vs_torch"):
        assert isinstance(fig[k], float) and fig[k] > 0, k
    assert fig["hops"] == 300 and fig["hop_p50_ms"] <= fig["hop_p99_ms"] <= fig["hop_max_ms"]


def test_bench_runtime_reports_bandwidth_and_quantised_bundles_side_by_side(tmp_path, capsys):
    pytest.importorskip("torch")
    j = tmp_path / "bench.json"
    rc = main(["bench", "runtime", "--hops", "200", "--ref-hops", "10", "--channels", "4", "--fs", "400",
               "--quantize", "w8", "--int8", "--json", str(j)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "weight streaming vs a plain read" in out and "% of the reference" in out
    assert "w8 bundle (same models)" in out and "int8 bundle (same models)" in out
    assert "goals, w8 bundle" in out and "goals, float32 bundle" in out
    fig = json.loads(j.read_text())
    assert fig["memory_bandwidth_ref_gbps"] > 0 and fig["weights_bytes"] > 0
    ws = fig["weight_streaming"]
    assert set(ws) >= {"cpp", "onnxruntime_python", "torch", "cpp_w8", "cpp_int8"}
    assert all(v["gbps"] > 0 and v["fraction_of_ref"] > 0 for v in ws.values())
    for k in ("w8", "int8"):
        q = fig["quantized"][k]
        assert q["hop_p50_ms"] > 0 and q["weights_bytes"] < fig["weights_bytes"] / 2, k  # 8-bit heads
        assert q["angle_dev_vs_fp32_max_deg"] >= 0 and set(q["goals_met"]) >= {"p50 <= 1.0 ms", "p99 <= 1.5 ms"}
    assert fig["int8"] == fig["quantized"]["int8"]  # the first JSON layout is kept


def test_bench_runtime_quantize_refuses_a_bundle(capsys):
    assert main(["bench", "runtime", "--bundle", str(DATA / "decoupled"), "--quantize", "w8"]) == 2
    assert "gaitcast export --quantize" in capsys.readouterr().err
