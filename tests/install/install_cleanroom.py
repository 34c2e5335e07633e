"""A new user's machine, made inside this one, for the install tests.

What "clean" means here, and how each part is made:
- the sources are the working tree as a fresh clone has it (tracked files plus untracked files git
  does not ignore; no .deps/, .venv/ or build/), copied into a temporary folder;
- PATH holds only a fresh venv's bin/ and the C/C++ toolchain (compiler, assembler, linker, archiver)
  linked into a folder of its own: no system cmake, ninja, apt-get, curl or pkg-config;
- the system's Eigen, nlohmann/json, GoogleTest and ONNX Runtime headers and CMake packages are
  hidden by bind-mounting an empty folder over them in a private mount namespace (`unshare -m` as
  root, `unshare -rm` otherwise), so neither CMake nor the compiler's default /usr/include can see
  them. Where no mount namespace can be made, `hiding_unavailable()` says why and the tests skip.
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# System copies of the build dependencies a Debian/Ubuntu developer machine may have.
SYSTEM_DEPENDENCY_DIRS = [
    "/usr/include/eigen3", "/usr/share/eigen3", "/usr/lib/cmake/eigen3", "/usr/share/cmake/eigen3",
    "/usr/include/nlohmann", "/usr/share/cmake/nlohmann_json", "/usr/lib/cmake/nlohmann_json",
    "/usr/include/gtest", "/usr/include/gmock", "/usr/lib/x86_64-linux-gnu/cmake/GTest",
    "/usr/lib/aarch64-linux-gnu/cmake/GTest", "/usr/lib/cmake/GTest",
    "/usr/include/onnxruntime", "/usr/lib/x86_64-linux-gnu/cmake/onnxruntime",
    "/usr/lib/aarch64-linux-gnu/cmake/onnxruntime",
]

TOOLCHAIN = ["cc", "c++", "gcc", "g++", "as", "ld", "ar", "ranlib", "nm", "strip", "objcopy",
             "objdump", "readelf"]


def copy_worktree(dest: Path, repo: Path = REPO) -> Path:
    """Copies what a fresh clone of `repo` has, with the working tree's uncommitted edits."""
    out = subprocess.run(["git", "-C", str(repo), "ls-files", "-z", "--cached", "--others",
                          "--exclude-standard"], check=True, capture_output=True).stdout
    for rel in filter(None, out.decode().split("\0")):
        src = repo / rel
        if not src.is_file():           # deleted in the working tree, or a submodule
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    return dest


def make_venv(path: Path) -> Path:
    """A fresh venv (pip only) from the interpreter running the tests; returns its python."""
    venv.EnvBuilder(with_pip=True, clear=True, symlinks=True).create(path)
    return path / "bin" / "python"


def toolchain_bin(dest: Path, with_compiler: bool = True) -> Path:
    """A folder with links to the C/C++ toolchain (and ccache, when present), nothing else."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in (TOOLCHAIN + ["ccache"]) if with_compiler else []:
        found = shutil.which(name)
        if found:
            link = dest / name
            if not link.exists():
                link.symlink_to(found)
    return dest


def clean_env(venv_python: Path, toolchain: Path | None, tmp: Path) -> dict[str, str]:
    """The environment of a new user's shell: PATH = venv + toolchain, no dependency hints."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("CMAKE_", "SKBUILD", "PYTHON", "VIRTUAL_ENV", "CCACHE_"))
           and k not in ("ONNXRUNTIME_ROOT", "GAITCAST_ORT_LIBRARY", "CC", "CXX", "CPATH",
                         "C_INCLUDE_PATH", "CPLUS_INCLUDE_PATH", "PKG_CONFIG_PATH", "PIP_REQUIRE_VIRTUALENV")}
    parts = [str(venv_python.parent)] + ([str(toolchain)] if toolchain else [])
    env["PATH"] = os.pathsep.join(parts)
    env["TMPDIR"] = str(tmp)
    env["ORT_DISABLE_TELEMETRY"] = "1"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    # ccache speeds up a rerun where it exists; the build never needs it.
    if toolchain and (toolchain / "ccache").exists():
        for lang in ("C", "CXX"):
            env[f"CMAKE_{lang}_COMPILER_LAUNCHER"] = "ccache"
        env["CCACHE_BASEDIR"] = str(tmp)
        if os.environ.get("CCACHE_DIR"):
            env["CCACHE_DIR"] = os.environ["CCACHE_DIR"]
    return env


UNSHARE = shutil.which("unshare") or "unshare"
MOUNT = shutil.which("mount") or "mount"


def _unshare_prefix() -> list[str]:
    flags = "-m" if os.geteuid() == 0 else "-rm"     # -r: a user namespace, for non-root users
    return [UNSHARE, flags, "--propagation", "private"]


def hiding_unavailable() -> str | None:
    """None when a private mount namespace can hide folders here, else the reason it cannot."""
    if not shutil.which("unshare") or not shutil.which("mount"):
        return "unshare/mount (util-linux) are not installed"
    with tempfile.TemporaryDirectory() as d:
        probe = _unshare_prefix() + [MOUNT, "--bind", d, d]
        r = subprocess.run(probe, capture_output=True, text=True)
    if r.returncode != 0:
        return f"cannot make a private mount namespace ({' '.join(probe[:2])}): {r.stderr.strip()}"
    return None


def run_hidden(cmd: list[str], *, env: dict[str, str], cwd: Path, empty: Path, log: Path,
               timeout: float) -> subprocess.CompletedProcess:
    """Runs cmd with the system's dependency folders hidden, output (both streams) into log."""
    empty.mkdir(parents=True, exist_ok=True)
    mounts = [f"{MOUNT} --bind {shlex.quote(str(empty))} {d}" for d in SYSTEM_DEPENDENCY_DIRS
              if os.path.isdir(d)]
    script = " && ".join(mounts + ['exec "$@"'])
    full = _unshare_prefix() + ["/bin/sh", "-c", script, "sh"] + cmd
    with open(log, "w") as f:
        r = subprocess.run(full, env=env, cwd=cwd, stdout=f, stderr=subprocess.STDOUT,
                           timeout=timeout)
    return r


def run_logged(cmd: list[str], *, env: dict[str, str], cwd: Path, log: Path,
               timeout: float) -> subprocess.CompletedProcess:
    with open(log, "w") as f:
        return subprocess.run(cmd, env=env, cwd=cwd, stdout=f, stderr=subprocess.STDOUT,
                              timeout=timeout)


def tail(log: Path, n: int = 60) -> str:
    lines = log.read_text(errors="replace").splitlines()
    return "\n".join(lines[-n:])


def python_of_tests() -> str:
    return sys.executable
