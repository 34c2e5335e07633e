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


def library_path() -> str:
    env = os.environ.get("GAITCAST_ORT_LIBRARY")
    if env:
        return env
    spec = importlib.util.find_spec("onnxruntime")
    if spec and spec.origin:
        found = sorted(glob.glob(os.path.join(os.path.dirname(spec.origin), "capi", "libonnxruntime.so*")))
        if found:
            return found[-1]
    return "libonnxruntime.so.1"


def load_library():
    """The process's ONNX Runtime library for the C++ core (loaded once)."""
    from gaitcast import _core

    return _core.ort.Library.load(library_path())
