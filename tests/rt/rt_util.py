"""Helpers of the gaitcast-rt tests: a recording in gaitcast's CSV convention (both `gaitcast run`
and gaitcast-rt replay it), and runners for the two programs."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from session_fixtures import BUNDLE, bundle_recording


def recording_csv(folder, repeats=2, channels=("RF", "VL", "BF"), seed=0) -> Path:
    from gaitcast.data.csvfmt import write_csv

    rec = bundle_recording(repeats=repeats, seed=seed, channels=channels)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return write_csv(rec, folder / f"rec{len(channels)}.csv")


def simulator(folder, link="uart", faults=()):
    """gaitcast-sim in its own process on a pty (the demo's and the session tests' fixture)."""
    from gaitcast.apps.simulator import SimOptions, SimulatorProcess
    return SimulatorProcess(folder, SimOptions(link=link, faults=list(faults)))


def lsl_library_path() -> str | None:
    """pylsl's liblsl (pylsl/lib/liblsl.so.2), found without importing pylsl (importing it loads the
    library, which must not happen before LSLAPICFG is set)."""
    import importlib.util

    spec = importlib.util.find_spec("pylsl")
    if spec is None or spec.origin is None:
        return None
    lib = Path(spec.origin).parent / "lib"
    for name in ("liblsl.so.2", "liblsl.so"):
        if (lib / name).is_file():
            return str(lib / name)
    found = sorted(lib.glob("liblsl*.so*"))
    return str(found[0]) if found else None


def start_rt(exe, env, *args) -> subprocess.Popen:
    return subprocess.Popen([str(exe), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def run_rt(exe, env, *args, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, env=env, timeout=timeout)


def run_python(*args, timeout=90) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    return subprocess.run([sys.executable, "-m", "gaitcast", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


__all__ = ["BUNDLE", "lsl_library_path", "recording_csv", "simulator", "start_rt", "run_rt", "run_python"]
