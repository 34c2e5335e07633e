"""A manylinux wheel that runs where no compiler is (issue 14, item 4).

The wheel of the clean build (conftest: the file `python -m pip wheel .` writes) goes through
`auditwheel repair` (PyPI auditwheel + patchelf) into a manylinux wheel; a fresh venv with torch
(the demo trains) and that wheel, and a PATH with nothing but the venv, runs `gaitcast demo --quick`
from the repository root and from another folder.
"""
from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

import install_cleanroom as room

pytestmark = [pytest.mark.install, pytest.mark.slow]

DEMO_TIMEOUT_S = 1800     # ~1 min on an idle 2-core machine, 6 under a load average of 16


def test_auditwheel_repair_gives_a_manylinux_wheel_with_nothing_to_bundle(repaired_wheel):
    name = repaired_wheel.wheel.name
    m = re.fullmatch(r"gaitcast-[\d.]+-cp3\d+-cp3\d+-(manylinux_\d+_\d+_(?:x86_64|aarch64)"
                     r"(?:\.manylinux\w+)*)\.whl", name)
    assert m, f"not a manylinux wheel: {name}"
    assert f'consistent with the following platform tag: "{m.group(1).split(".")[0]}"' in \
        " ".join(repaired_wheel.show.split())
    # ONNX Runtime is loaded by path at run time and nothing else outside the manylinux policy is
    # linked, so auditwheel has nothing to copy in: a wheel with gaitcast.libs/ means a new link
    # dependency that should be avoided (or deliberately bundled, with this test changed).
    with zipfile.ZipFile(repaired_wheel.wheel) as z:
        names = z.namelist()
    bundled = [n for n in names if n.split("/")[0].endswith(".libs")]
    assert bundled == [], f"auditwheel bundled shared libraries: {bundled}"
    assert any(re.fullmatch(r"gaitcast/_core\.cpython-\S+\.so", n) for n in names)
    assert any(re.fullmatch(r"gaitcast_sim/_firmware\.cpython-\S+\.so", n) for n in names)


def _demo(wheel_venv, cwd: Path, out: Path, log: Path) -> dict:
    r = room.run_logged([str(wheel_venv.python.parent / "gaitcast"), "demo", "--quick", "--out", str(out)],
                        env=wheel_venv.env, cwd=cwd, log=log, timeout=DEMO_TIMEOUT_S)
    assert r.returncode == 0, f"gaitcast demo --quick from {cwd} failed:\n{room.tail(log)}"
    assert "gaitcast demo summary" in log.read_text(errors="replace")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["quick"] is True and summary["targets_sent"] > 0
    assert summary["telemetry_received"] > 0 and math.isfinite(summary["rmse_online"])
    assert (out / "report.md").is_file() and (out / "bundle" / "manifest.json").is_file()
    return summary


def test_demo_runs_from_the_wheel_without_a_compiler(wheel_venv, install_root, install_logs):
    path = wheel_venv.env["PATH"]
    for tool in ("c++", "g++", "gcc", "cc", "clang", "cmake"):
        assert shutil.which(tool, path=path) is None, f"{tool} is on the wheel venv's PATH"
    # the wheel's files, not the sources, whichever folder the command starts in
    site = subprocess.run([str(wheel_venv.python), "-c", "import gaitcast._core as c, gaitcast_sim._firmware as f;"
                           " print(c.__file__); print(f.__file__)"], env=wheel_venv.env, cwd=room.REPO,
                          capture_output=True, text=True)
    assert site.returncode == 0, site.stderr
    assert all(Path(p).is_relative_to(wheel_venv.python.parent.parent) for p in site.stdout.split())

    _demo(wheel_venv, room.REPO, install_root / "demo-from-root", install_logs / "demo-from-root.log")
    elsewhere = install_root / "elsewhere"
    elsewhere.mkdir(exist_ok=True)
    _demo(wheel_venv, elsewhere, elsewhere / "demo-out", install_logs / "demo-from-elsewhere.log")
