"""Where the C++ runtime finds the ONNX Runtime library.

Order: the GAITCAST_ORT_LIBRARY environment variable; the library inside the installed `onnxruntime`
wheel (onnxruntime/capi/libonnxruntime.so.*); the system's libonnxruntime.so.1 through the dynamic
loader. The wheel is located without importing it, so nothing loads before telemetry is off.
"""
from __future__ import annotations

import glob
import importlib.util
import os

import gaitcast  # noqa: F401  (sets ORT_DISABLE_TELEMETRY before any library loads)
from gaitcast import _core
from gaitcast.errors import ConfigError

SYSTEM_LIBRARY = "libonnxruntime.so.1"


def library_path() -> str:
    """The libonnxruntime to load, in the order above (the one locator: the runtime, the benchmarks
    and the tests all ask here)."""
    env = os.environ.get("GAITCAST_ORT_LIBRARY")
    if env:
        if not os.path.isfile(env):
            raise ConfigError(f"GAITCAST_ORT_LIBRARY={env} is not a file; point it at a libonnxruntime.so "
                              "or unset it to use the onnxruntime wheel's library")
        return env
    spec = importlib.util.find_spec("onnxruntime")
    if spec and spec.origin:
        capi = os.path.join(os.path.dirname(spec.origin), "capi")
        found = sorted(glob.glob(os.path.join(capi, "libonnxruntime.so*")))
        if found:
            return found[-1]
        raise ConfigError(f"no libonnxruntime.so* in {capi}; reinstall onnxruntime "
                          "(pip install --force-reinstall onnxruntime) or set GAITCAST_ORT_LIBRARY")
    # No wheel: a board's own build or the system's, through the dynamic loader (rpath, ldconfig).
    return SYSTEM_LIBRARY


def load_library():
    """The process's ONNX Runtime library for the C++ core (loaded once)."""
    return _core.ort.Library.load(library_path())
