"""gaitcast-rt, the board program without Python, against the simulator over a pseudo-terminal.

The binary: $GAITCAST_RT, else build/cpp/cpp/rt/gaitcast-rt (what `make test-cpp` builds, and
`make test` runs that first); when it is missing it is built here with CMake."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "online"))   # session_fixtures: the runtime's fixture bundle


def _build() -> Path:
    build = REPO / "build" / "cpp"
    if not (build / "build.ninja").is_file() and not (build / "Makefile").is_file():
        subprocess.run(["cmake", "-S", str(REPO), "-B", str(build), "-G", "Ninja",
                        f"-DPython3_EXECUTABLE={sys.executable}"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build), "--target", "gaitcast-rt"], check=True, capture_output=True)
    return build / "cpp" / "rt" / "gaitcast-rt"


@pytest.fixture(scope="session")
def rt_exe() -> Path:
    env = os.environ.get("GAITCAST_RT")
    exe = Path(env) if env else REPO / "build" / "cpp" / "cpp" / "rt" / "gaitcast-rt"
    if not exe.is_file():
        if env:
            pytest.fail(f"GAITCAST_RT={env} does not exist")
        exe = _build()
    return exe


@pytest.fixture(scope="session")
def rt_env() -> dict:
    from gaitcast.ort import library_path

    env = dict(os.environ)
    env["GAITCAST_ORT_LIBRARY"] = library_path()
    env["ORT_DISABLE_TELEMETRY"] = "1"
    return env
