"""gaitcast: knee-angle prediction from surface EMG for exoskeletons and prostheses.

Importing gaitcast switches ONNX Runtime's telemetry off for this process (ORT_DISABLE_TELEMETRY=1)
unless the user set the variable themselves; it must happen before onnxruntime's library loads, so
every module of the package that uses ONNX Runtime imports it through gaitcast.
"""
import os as _os

_os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")

__version__ = "0.1.0"

from gaitcast.errors import GaitcastError  # noqa: E402


def __getattr__(name):
    # Heavy parts load on first use so that `import gaitcast` stays fast and torch-free.
    if name == "Runtime":
        from gaitcast.runtime import Runtime  # deferred: keeps `import gaitcast` light (no _core)

        return Runtime
    raise AttributeError(f"module 'gaitcast' has no attribute {name!r}")


__all__ = ["GaitcastError", "__version__"]
