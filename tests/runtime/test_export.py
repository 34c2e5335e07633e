"""Export of the training side's networks: checker-clean self-contained ONNX (opset >= 17), ONNX
Runtime vs torch <= 1e-4 on random and real windows, and the C++ runtime fed random block sizes
matching the torch engine to <= 1e-3 deg on a whole recording."""
import hashlib
import json

import numpy as np
import pytest

pytest.importorskip("torch")

import onnx  # noqa: E402

from gaitcast.training.export import PARITY_TOL, _random_windows, onnx_vs_torch, real_windows  # noqa: E402
from gaitcast.predict import offline_predict, onnx_functions, runtime_predict  # noqa: E402
from gaitcast.training.export import torch_functions  # noqa: E402
from runtimehelpers import SMALL  # noqa: E402


def test_onnx_files_are_self_contained_checker_clean_and_fixed_shape(exported):
    b, *_ = exported["A,B,C"]
    man = json.loads((b / "manifest.json").read_text())
    C, L = SMALL["C"], SMALL["L"]
    expect = {"timing.onnx": {"phase": [1, 2]}, "model.onnx": {"pattern": [1, 1], "amplitude": [1, 2]}}
    for fname, outs in expect.items():
        m = onnx.load(b / fname)
        onnx.checker.check_model(m, full_check=True)
        assert max(o.version for o in m.opset_import if o.domain in ("", "ai.onnx")) >= 17
        assert not any(t.data_location == onnx.TensorProto.EXTERNAL for t in m.graph.initializer)
        assert [(i.name, [d.dim_value for d in i.type.tensor_type.shape.dim]) for i in m.graph.input] == [("window", [1, C, L])]
        assert {o.name: [d.dim_value for d in o.type.tensor_type.shape.dim] for o in m.graph.output} == outs
        entry = man["models"]["timing" if fname == "timing.onnx" else "model"]
        assert entry["sha256"] == hashlib.sha256((b / fname).read_bytes()).hexdigest()
        assert entry["size_bytes"] == (b / fname).stat().st_size
    assert not any("decoder" in n.name for n in onnx.load(b / "model.onnx").graph.initializer)  # dropped
    assert man["schema_version"] == 1 and man["channels"] == ["RF", "VL", "TA", "BF"]
    assert man["window"] == {**man["window"], "length": L, "stride": SMALL["S"], "horizon": SMALL["H"]}
    assert len(man["activation_mask"]["values"]) == 100 and man["variant"] == {"decoupled": True, "activation_filter": True}
    assert man["provenance"]["gaitcast_version"] and "parity" in man["provenance"]


@pytest.mark.parametrize("variant", ["A,B,C", "none"])
def test_onnx_runtime_matches_torch_on_random_and_real_windows(exported, synth_recording, variant):
    b, model, timing, parity = exported[variant]
    assert all(v <= PARITY_TOL for v in parity.values()) and any(k.endswith("real_max_abs") for k in parity)
    man = json.loads((b / "manifest.json").read_text())
    from gaitcast import dsp

    real = real_windows(synth_recording.emg, SMALL["fs"], dsp.ChainDesign.from_dict(man["filter"]),
                        man["calibration"]["mean"], man["calibration"]["std"], SMALL["L"], n=5)
    rnd = _random_windows(5, SMALL["C"], SMALL["L"], seed=9)
    for w in (rnd, real):
        assert onnx_vs_torch(model, (b / "model.onnx").read_bytes(), w) <= PARITY_TOL
        if timing is not None:
            assert onnx_vs_torch(timing, (b / "timing.onnx").read_bytes(), w) <= PARITY_TOL
    if variant == "none":
        assert man["models"]["timing"] is None and man["activation_mask"] is None


@pytest.mark.parametrize("variant", ["A,B,C", "none"])
def test_cpp_engine_in_random_blocks_matches_torch_engine_everywhere(exported, synth_recording, variant):
    b, model, timing, _ = exported[variant]
    man = json.loads((b / "manifest.json").read_text())
    raw = synth_recording.emg
    ref = offline_predict(man, raw, *torch_functions(timing, model, man["variant"]["decoupled"]))
    got = runtime_predict(b, raw, "random", seed=5)
    np.testing.assert_array_equal(got["sample_index"], ref["sample_index"])
    assert len(got["sample_index"]) == (len(raw) - SMALL["L"]) // SMALL["S"] + 1
    np.testing.assert_array_equal(got["flags"], ref["flags"])
    worst = float(np.max(np.abs(got["angle_deg"] - ref["angle_deg"])))
    assert worst <= 1e-3, f"C++ vs torch: {worst:.2e} deg"
    assert np.ptp(ref["angle_deg"]) > 1.0  # the comparison is over a moving output
    for f in ("pattern", "mu", "sigma", "phase_start", "phase_end"):
        np.testing.assert_allclose(got[f], ref[f], atol=1e-3, equal_nan=True, err_msg=f)
    onnx_res = offline_predict(man, raw, *onnx_functions(b))
    assert float(np.max(np.abs(onnx_res["angle_deg"] - ref["angle_deg"]))) <= 1e-3


def test_export_refuses_to_overwrite_and_writes_nothing_half(exported, tmp_path):
    from gaitcast.errors import ConfigError
    from gaitcast.bundle.manifest import write_bundle

    b, *_ = exported["none"]
    man = json.loads((b / "manifest.json").read_text())
    args = dict(channels=man["channels"], fs=man["fs_hz"], window_length=SMALL["L"], stride=SMALL["S"],
                horizon=SMALL["H"], design=man["filter"], mean=man["calibration"]["mean"],
                std=man["calibration"]["std"], model_onnx=(b / "model.onnx").read_bytes(), decoupled=False,
                activation_filter=False)
    with pytest.raises(ConfigError, match="exists; pass --force"):
        write_bundle(b, **args)
    with pytest.raises(ConfigError, match="needs the principal mask and the timing predictor"):
        write_bundle(tmp_path / "x", **{**args, "activation_filter": True})
    assert not (tmp_path / "x").exists() and not list(tmp_path.glob(".x.*"))


@pytest.mark.parametrize("name", ["stcnn", "lstm", "tcn", "transformer", "envelope"])
def test_baselines_export_and_match_torch(name):
    import torch

    from gaitcast.training.export import export_onnx, main_export_module
    from gaitcast.training.models import build_model

    torch.manual_seed(0)
    m = main_export_module(build_model(name, SMALL["C"], SMALL["L"]).eval())
    data = export_onnx(m, SMALL["C"], SMALL["L"], ("angle",))
    assert onnx_vs_torch(m, data, _random_windows(3, SMALL["C"], SMALL["L"])) <= PARITY_TOL


def test_a_model_onnx_cannot_express_is_refused_by_name():
    from gaitcast.errors import BundleError
    from gaitcast.training.export import export_onnx, main_export_module
    from gaitcast.training.models import build_model

    m = main_export_module(build_model("timesnet", SMALL["C"], SMALL["L"]).eval())
    with pytest.raises(BundleError, match=r"cannot be exported to ONNX opset 17: .*fft_rfft"):
        export_onnx(m, SMALL["C"], SMALL["L"], ("angle",))
