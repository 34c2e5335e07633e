"""Session fixtures for the install tests: one build per session, shared by every test here.

`clean_install` runs the README's user install, `python -m pip install .`, in a fresh venv, from a
clean copy of the working tree, on a machine made to look like a new user's (install_cleanroom.py).
`--no-clean` only keeps pip's temporary folders, so the wheel that this very build made can be
taken from pip's ephemeral wheel cache: that is the file `python -m pip wheel .` writes (both run
the same PEP 517 build_wheel), and building it a second time would double the tests' CI time.
Big folders (venvs with torch, pip's build environment) are removed when the session ends; the logs
stay in pytest's temporary folder.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

import install_cleanroom as room

INSTALL_TIMEOUT_S = 3600    # a 2-core machine shared with other work took 12 min
TORCH = "torch==2.13.0"     # the CPU build (a looser pin pulls CUDA)


@dataclass
class CleanInstall:
    root: Path          # the temporary machine: src/, venv/, toolchain/, pip's leftovers
    src: Path           # the clean copy of the working tree
    python: Path        # the fresh venv's interpreter, with gaitcast installed (not editable)
    env: dict           # that venv's clean environment (PATH: venv + toolchain)
    log: str            # pip's verbose output, CMake's configure lines included
    wheel: Path         # the wheel this build made
    hidden: list        # the system folders hidden from the build


def _pip_log(logs: Path, name: str) -> Path:
    return logs / f"{name}.log"


@pytest.fixture(scope="session")
def install_root():
    root = Path(tempfile.mkdtemp(prefix="gaitcast-install-"))
    yield root
    shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="session")
def install_logs(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("install-logs")


@pytest.fixture(scope="session")
def clean_install(install_root: Path, install_logs: Path) -> CleanInstall:
    why = room.hiding_unavailable()
    if why:
        pytest.skip(f"the system's build dependencies cannot be hidden here: {why}")
    src = room.copy_worktree(install_root / "src")
    python = room.make_venv(install_root / "venv")
    env = room.clean_env(python, room.toolchain_bin(install_root / "toolchain"), install_root)
    log = _pip_log(install_logs, "pip-install")
    r = room.run_hidden([str(python), "-m", "pip", "install", "-v", "--no-clean", "."], env=env,
                        cwd=src, empty=install_root / "empty", log=log, timeout=INSTALL_TIMEOUT_S)
    assert r.returncode == 0, f"python -m pip install . failed ({log}):\n{room.tail(log)}"
    wheels = sorted(install_root.glob("pip-ephem-wheel-cache-*/wheels/**/gaitcast-*.whl"))
    assert len(wheels) == 1, f"expected the build's one wheel in pip's kept cache, found {wheels}"
    hidden = [d for d in room.SYSTEM_DEPENDENCY_DIRS if os.path.isdir(d)]
    return CleanInstall(install_root, src, python, env, log.read_text(errors="replace"),
                        wheels[0], hidden)


@pytest.fixture(scope="session")
def auditwheel(install_root: Path, install_logs: Path) -> Path:
    """A venv with auditwheel and patchelf from PyPI; returns its bin/ folder."""
    python = room.make_venv(install_root / "tools")
    log = _pip_log(install_logs, "pip-auditwheel")
    r = room.run_logged([str(python), "-m", "pip", "install", "auditwheel", "patchelf"],
                        env=room.clean_env(python, None, install_root), cwd=install_root, log=log,
                        timeout=600)
    assert r.returncode == 0, f"pip install auditwheel patchelf failed:\n{room.tail(log)}"
    return python.parent


@dataclass
class Repaired:
    wheel: Path
    show: str           # `auditwheel show` of the repaired wheel
    repair_log: str


@pytest.fixture(scope="session")
def repaired_wheel(clean_install: CleanInstall, auditwheel: Path, install_logs: Path) -> Repaired:
    out = clean_install.root / "wheelhouse"
    env = room.clean_env(auditwheel / "python", None, clean_install.root)
    log = _pip_log(install_logs, "auditwheel-repair")
    r = room.run_logged([str(auditwheel / "auditwheel"), "repair", "-w", str(out),
                         str(clean_install.wheel)], env=env, cwd=clean_install.root, log=log,
                        timeout=600)
    assert r.returncode == 0, f"auditwheel repair failed:\n{room.tail(log)}"
    wheels = sorted(out.glob("gaitcast-*.whl"))
    assert len(wheels) == 1, f"auditwheel repair wrote {wheels}"
    show = subprocess.run([str(auditwheel / "auditwheel"), "show", str(wheels[0])], env=env,
                          capture_output=True, text=True, timeout=300)
    assert show.returncode == 0, show.stderr
    return Repaired(wheels[0], show.stdout, log.read_text(errors="replace"))


@dataclass
class WheelVenv:
    python: Path
    env: dict           # PATH: the venv's bin/ only, no compiler


@pytest.fixture(scope="session")
def wheel_venv(repaired_wheel: Repaired, install_root: Path, install_logs: Path) -> WheelVenv:
    """A fresh venv with torch (CPU, for the demo's training) and the manylinux wheel, no compiler."""
    python = room.make_venv(install_root / "wheel-venv")
    env = room.clean_env(python, None, install_root)
    for what, args in (("torch", [TORCH]), ("wheel", [str(repaired_wheel.wheel)])):
        log = _pip_log(install_logs, f"pip-wheel-venv-{what}")
        r = room.run_logged([str(python), "-m", "pip", "install", *args], env=env,
                            cwd=install_root, log=log, timeout=1800)
        assert r.returncode == 0, f"pip install {' '.join(args)} failed:\n{room.tail(log)}"
    return WheelVenv(python, env)
