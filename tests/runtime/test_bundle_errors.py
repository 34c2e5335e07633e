"""Bad bundles are refused with a message naming the file and the problem; nothing half-loaded."""
import json

import pytest

import gaitcast
from gaitcast.errors import BundleError
from gaitcast.bundle.manifest import read_manifest


def test_missing_model_file(bundle_copy):
    b = bundle_copy()
    (b / "timing.onnx").unlink()
    with pytest.raises(BundleError, match=r"'timing.onnx' is missing"):
        gaitcast.Runtime(b)


def test_altered_model_file(bundle_copy):
    b = bundle_copy()
    data = bytearray((b / "model.onnx").read_bytes())
    data[300] ^= 0xFF
    (b / "model.onnx").write_bytes(bytes(data))
    with pytest.raises(BundleError, match=r"'model.onnx' was altered: SHA-256 [0-9a-f]{64} does not match"):
        gaitcast.Runtime(b)


def test_truncated_onnx_file(bundle_copy):
    b = bundle_copy()
    data = (b / "model.onnx").read_bytes()
    (b / "model.onnx").write_bytes(data[: len(data) // 2])
    with pytest.raises(BundleError, match=r"'model.onnx' is \d+ bytes, the manifest says \d+ \(truncated\)"):
        gaitcast.Runtime(b)


def test_truncated_onnx_with_a_matching_manifest_is_refused_by_onnx_runtime(bundle_copy):
    """Even a manifest re-hashed over a truncated file does not get a runtime: the model fails to load
    and the error names it."""
    import hashlib

    b = bundle_copy()
    data = (b / "model.onnx").read_bytes()[:500]
    (b / "model.onnx").write_bytes(data)
    man = json.loads((b / "manifest.json").read_text())
    man["models"]["model"].update(sha256=hashlib.sha256(data).hexdigest(), size_bytes=len(data))
    (b / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(BundleError, match=r"bundle model 'model.onnx' cannot be loaded"):
        gaitcast.Runtime(b)


def test_other_schema_version(bundle_copy):
    b = bundle_copy()
    man = json.loads((b / "manifest.json").read_text())
    man["schema_version"] = 99
    (b / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(BundleError, match=r"schema version 99, this runtime reads version 1; re-export"):
        gaitcast.Runtime(b)
    with pytest.raises(BundleError, match="schema version 99"):
        read_manifest(b)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.pop("channels"), r"field 'channels' is missing"),
    (lambda m: m["calibration"].update(mean=[0.0]), r"'calibration.mean' must hold 3 values, got 1"),
    (lambda m: m["window"].update(length=1.5), r"'window.length' must be an integer"),
    (lambda m: m["activation_mask"]["values"].pop(), r"'activation_mask.values' must hold 50 rows"),
    (lambda m: m["safety"].update(min_angle_deg=100.0), r"min_angle_deg < max_angle_deg"),
    (lambda m: m["models"]["model"].update(file="../model.onnx"), r"must be a file name inside the bundle"),
    (lambda m: m["filter"].update(fs=1000.0), r"'filter.fs' is 1000"),
    (lambda m: m["models"]["model"].update(prepack_weights="no"), r"'models.model.prepack_weights' must be true or false"),
])
def test_bad_manifest_fields(bundle_copy, edit, message):
    b = bundle_copy()
    man = json.loads((b / "manifest.json").read_text())
    edit(man)
    (b / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(BundleError, match=message):
        gaitcast.Runtime(b)


def test_not_a_bundle(tmp_path):
    with pytest.raises(BundleError, match="not a folder"):
        gaitcast.Runtime(tmp_path / "nope")
    with pytest.raises(BundleError, match="manifest.json is missing"):
        gaitcast.Runtime(tmp_path)
    (tmp_path / "manifest.json").write_text("{")
    with pytest.raises(BundleError, match="not valid JSON"):
        gaitcast.Runtime(tmp_path)


@pytest.mark.parametrize("prepack", [True, False, None])
def test_prepack_weights_is_optional_and_does_not_change_the_predictions(bundle_copy, prepack):
    """A bundle without the field (older exports) loads with prepacking on; either setting gives the
    same predictions to float32 rounding (it only changes how ONNX Runtime lays out the weights)."""
    from gaitcast.predict import runtime_predict
    from runtimehelpers import DATA, fixture_recording

    raw = fixture_recording()
    ref = runtime_predict(DATA / "decoupled", raw)["raw_angle_deg"]
    b = bundle_copy()
    man = json.loads((b / "manifest.json").read_text())
    for entry in man["models"].values():
        if entry is not None:
            entry.pop("prepack_weights", None)
            if prepack is not None:
                entry["prepack_weights"] = prepack
    (b / "manifest.json").write_text(json.dumps(man))
    got = runtime_predict(b, raw)["raw_angle_deg"]
    assert abs(got - ref).max() <= 1e-4
