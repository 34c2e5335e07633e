"""`python -m pip install .` on a machine with only Python and a C++ compiler (issue 14, item 3).

What this proves: with the system's Eigen, nlohmann/json, GoogleTest and ONNX Runtime headers and
CMake packages hidden (empty folders mounted over them, so not even the compiler's default
/usr/include has them), with no .deps/, and with no cmake, ninja or apt-get on PATH, the README's
install command builds and installs gaitcast; each dependency's configure line names where it came
from: a build requirement in pip's isolated build environment, or the headers fetched by the build.
It needs PyPI and Debian's archive, as a user's install does.
"""
from __future__ import annotations

import re
import subprocess

import pytest

import install_cleanroom as room

pytestmark = [pytest.mark.install, pytest.mark.slow]


def test_the_clean_room_hides_the_system_dependencies(clean_install):
    """The hiding works: inside the namespace the system folders are empty, and PATH has no
    cmake, ninja or apt-get (outside it, this machine has them: `make test` installs them)."""
    assert clean_install.hidden, "this machine has none of the system packages: nothing to hide"
    log = clean_install.root / "hidden-check.log"
    probe = ("import os, shutil, sys; dirs = sys.argv[1:]; "
             "print('\\n'.join([f'{d}/{e}' for d in dirs for e in os.listdir(d)] + "
             "[t for t in ('cmake', 'ninja', 'apt-get') if shutil.which(t)]))")
    r = room.run_hidden([str(clean_install.python), "-c", probe, *clean_install.hidden],
                        env=clean_install.env, cwd=clean_install.root,
                        empty=clean_install.root / "empty", log=log, timeout=60)
    assert r.returncode == 0, log.read_text()
    seen = log.read_text().split()
    assert seen == [], f"visible inside the clean room: {seen}"


def test_pip_install_needs_only_python_and_a_compiler(clean_install):
    log = clean_install.log
    # cmake and ninja: none on PATH, so scikit-build-core took them from PyPI
    assert re.search(r"Successfully installed .*\bcmake-\d", log), "cmake did not come from PyPI"
    # each dependency, and where the build found it
    assert re.search(r"gaitcast: Eigen 3\.4\.\d+ from \S*/pip-build-env-\S+/cmeel\.prefix/", log), \
        "Eigen did not come from the cmeel-eigen build requirement"
    assert re.search(r"gaitcast: nlohmann/json 3\.\d+\.\d+ from \S*/pip-build-env-\S+/nlohmann_json/include",
                     log), "nlohmann/json did not come from the nlohmann-json build requirement"
    assert re.search(r"gaitcast: fetching the ONNX Runtime headers: Debian trixie libonnxruntime-dev "
                     r"\S+ from https://deb\.debian\.org/debian/pool/main/o/onnxruntime/\S+\.deb "
                     r"\(SHA-256 checked\)", log), "the build did not say what it fetched from where"
    assert re.search(r"gaitcast: ONNX Runtime headers in \S*/build/py-\S+/_deps/onnxruntime/include", log)
    assert "pybind11" in log and re.search(r"Found pybind11: \S*/pip-build-env-\S+/pybind11/", log)
    # the installed extension modules import
    r = subprocess.run([str(clean_install.python), "-c",
                        "import gaitcast._core, gaitcast_sim._firmware; print('ok')"],
                       env=clean_install.env, cwd=clean_install.root, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_every_missing_dependency_is_named_with_its_fix(clean_install, install_logs):
    """Configure by hand, each dependency withheld in turn: each stop names it and its fix."""
    # the executables of PyPI's cmake and ninja in pip's kept build environment
    cmake = next(clean_install.root.glob("pip-build-env-*/*/lib/python*/site-packages/cmake/data/bin/cmake"), None)
    ninja = next((p for p in clean_install.root.glob("pip-build-env-*/*/bin/ninja")
                  if p.read_bytes()[:4] == b"\x7fELF"), None)
    assert cmake and ninja, "pip's kept build environment has no cmake or ninja executable"
    build = clean_install.root / "configure-errors"
    env = clean_install.env
    base = [str(cmake), "-S", str(clean_install.src), "-B", str(build), "-G", "Ninja",
            f"-DCMAKE_MAKE_PROGRAM={ninja}",
            "-DGAITCAST_BUILD_TESTS=OFF", "-DGAITCAST_BUILD_EXAMPLES=OFF",
            f"-DPython3_EXECUTABLE={clean_install.python}"]   # a venv without the build requirements

    def configure(name, *extra):
        log = install_logs / f"configure-{name}.log"
        r = room.run_hidden(base + list(extra), env=env, cwd=clean_install.root,
                            empty=clean_install.root / "empty", log=log, timeout=600)
        return r.returncode, log.read_text(errors="replace")

    rc, out = configure("no-eigen")
    assert rc != 0 and "gaitcast: Eigen 3.4 not found" in out
    assert "sudo apt-get install libeigen3-dev" in out and "pip install cmeel-eigen" in out

    eigen_dir = next(clean_install.root.glob("pip-build-env-*/overlay/lib/python*/site-packages/"
                                             "cmeel.prefix/share/eigen3/cmake"))
    rc, out = configure("no-ort", f"-DEigen3_DIR={eigen_dir}", "-DGAITCAST_FETCH_ORT_HEADERS=OFF")
    assert rc != 0 and "gaitcast: ONNX Runtime headers (onnxruntime_cxx_api.h) not found" in out
    assert "not fetched: GAITCAST_FETCH_ORT_HEADERS is OFF" in out
    assert "scripts/fetch-ort-headers.sh" in out and "-DONNXRUNTIME_ROOT=" in out

    fetched = next(clean_install.src.glob("build/py-*/_deps/onnxruntime"))
    rc, out = configure("no-nlohmann", f"-DONNXRUNTIME_ROOT={fetched}")
    assert rc != 0 and "gaitcast: nlohmann/json 3.10 or newer not found" in out
    assert "sudo apt-get install nlohmann-json3-dev" in out and "pip install nlohmann-json" in out
