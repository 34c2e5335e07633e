"""Every path that loads ONNX Runtime switches its telemetry off first."""
import os
import subprocess
import sys

ENV = {k: v for k, v in os.environ.items() if k != "ORT_DISABLE_TELEMETRY"}


def run(code, env=ENV):
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.strip()


def test_importing_gaitcast_sets_the_variable():
    assert run("import os, gaitcast; print(os.environ['ORT_DISABLE_TELEMETRY'])") == "1"


def test_a_users_own_setting_is_kept():
    assert run("import os, gaitcast; print(os.environ['ORT_DISABLE_TELEMETRY'])",
               env={**ENV, "ORT_DISABLE_TELEMETRY": "0"}) == "0"


def test_the_cpp_loader_sets_it_before_loading_the_library():
    # gaitcast._core imported without gaitcast's __init__ having run its setdefault first is not
    # possible (it is a submodule), so unset it again and load through the C++ loader alone.
    code = (
        "import os, gaitcast._core as c; os.environ.pop('ORT_DISABLE_TELEMETRY');"
        "c.ort.disable_telemetry_env(); import ctypes; g = ctypes.CDLL(None).getenv;"
        "g.restype = ctypes.c_char_p; print(g(b'ORT_DISABLE_TELEMETRY').decode())"
    )
    assert run(code) == "1"


def test_the_cpp_loader_runs_the_tiny_model_like_python_onnxruntime():
    import numpy as np

    import gaitcast._core as core
    from gaitcast.ort import library_path

    lib = core.ort.Library.load(library_path())
    s = core.ort.Session(lib, "tests/models/tiny.onnx", [[2, 8]])
    x = np.linspace(-1, 1, 16, dtype=np.float32).reshape(2, 8)
    import onnxruntime as ort
    ref = ort.InferenceSession("tests/models/tiny.onnx", providers=["CPUExecutionProvider"]).run(None, {"x": x})[0]
    np.testing.assert_allclose(s.run([x])[0], ref, atol=1e-6)


def test_one_ort_locator_names_a_bad_override(monkeypatch, tmp_path):
    import pytest

    from gaitcast.errors import ConfigError
    from gaitcast.ort import library_path
    monkeypatch.setenv("GAITCAST_ORT_LIBRARY", str(tmp_path / "missing.so"))
    with pytest.raises(ConfigError, match="GAITCAST_ORT_LIBRARY=.*is not a file"):
        library_path()
    monkeypatch.delenv("GAITCAST_ORT_LIBRARY")
    assert "libonnxruntime.so" in library_path()
