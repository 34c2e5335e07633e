"""gaitcast-rt cross-built for aarch64, run under qemu-user against the simulator over a pty:
correctness only (emulated timing says nothing about a board, so no latency is checked).

The binary: $GAITCAST_RT_AARCH64, else build/aarch64/cpp/rt/gaitcast-rt (`make test-aarch64`,
which `make test` runs before pytest, builds it); when it is missing it is built here with the
toolchain file. ONNX Runtime: the aarch64 PyPI wheel's library (scripts/fetch-ort-aarch64.sh).
scripts/qemu-aarch64-run.sh runs it (a private mount namespace hides the host's CPU topology
from ONNX Runtime's cpuinfo, which crashes under qemu-user 7.2 otherwise)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rt_util import BUNDLE, recording_csv, run_rt, simulator
from gaitcast.online.session_log import load_session

REPO = Path(__file__).resolve().parents[2]
TOOLCHAIN = REPO / "cmake" / "toolchains" / "aarch64-linux-gnu.cmake"
QEMU_RUN = REPO / "scripts" / "qemu-aarch64-run.sh"
# 2.5 s of the recording at real time. Not slower: a target goes out per 50 ms of stream, so a
# replay at speed < 1 would starve the device's 150 ms watchdog. The small bundle's model keeps up
# under emulation (here 46 of 47 predictions sent); a late one is not sent by either build, so only
# the sample indices both sent are compared. Both builds replay alike.
SOURCE_OPTS = "?duration=2.5"


def _missing() -> str | None:
    for tool, pkg in (("aarch64-linux-gnu-g++", "crossbuild-essential-arm64"), ("qemu-aarch64", "qemu-user"),
                      ("unshare", "util-linux")):
        if shutil.which(tool) is None:
            return f"{tool} not found: install {pkg} (scripts/setup.sh does, as root)"
    if not Path("/usr/aarch64-linux-gnu/lib/ld-linux-aarch64.so.1").exists():
        return "no aarch64 C library in /usr/aarch64-linux-gnu: install crossbuild-essential-arm64"
    return None


@pytest.fixture(scope="module")
def aarch64_rt() -> tuple[Path, str]:
    why = _missing()
    if why:
        pytest.skip(why)
    lib = subprocess.run(["bash", str(REPO / "scripts" / "fetch-ort-aarch64.sh")], capture_output=True, text=True,
                         env={**os.environ, "PY": sys.executable}, cwd=REPO)
    if lib.returncode != 0:
        pytest.fail(f"scripts/fetch-ort-aarch64.sh failed: {lib.stderr[-2000:]}")
    lib_path = lib.stdout.strip().splitlines()[-1]
    env = os.environ.get("GAITCAST_RT_AARCH64")
    exe = Path(env) if env else REPO / "build" / "aarch64" / "cpp" / "rt" / "gaitcast-rt"
    if not exe.is_file():
        if env:
            pytest.fail(f"GAITCAST_RT_AARCH64={env} does not exist")
        build = REPO / "build" / "aarch64"
        subprocess.run(["cmake", "-S", str(REPO), "-B", str(build), "-G", "Ninja",
                        f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAIN}", f"-DGAITCAST_ORT_LIBRARY={lib_path}"],
                       check=True, capture_output=True)
        subprocess.run(["cmake", "--build", str(build), "--target", "gaitcast-rt"], check=True, capture_output=True)
    return exe, lib_path


def _sent(log_dir) -> dict[int, float]:
    c = load_session(log_dir).columns
    return {int(s): float(a) for s, a, act in zip(c["sample_index"], c["angle_deg"], c["action"]) if act == "sent"}


@pytest.mark.parametrize("link", ["uart", "can"])
def test_aarch64_gaitcast_rt_under_qemu_sends_the_x86_64_targets(tmp_path, rt_exe, rt_env, aarch64_rt, link):
    """Over UART (protocol v1) and CAN (MIT mode through slcan, legacy profile)."""
    exe, lib = aarch64_rt
    rec = recording_csv(tmp_path / "data", repeats=1)
    args = ["--bundle", BUNDLE, "--source", f"replay:{rec}{SOURCE_OPTS}", "--quiet", "--no-realtime"]
    sim_opts = []
    if link == "can":
        args += ["--link-option", "profile=legacy"]
        sim_opts = ["--profile", "legacy"]
    env = {**rt_env, "GAITCAST_ORT_LIBRARY": lib}
    sim = simulator(tmp_path / "sim-arm", link, sim_opts)
    try:
        arm = run_rt(QEMU_RUN, env, exe, *args, "--sink", sim.sink_spec, "--log", tmp_path / "arm", timeout=180)
    finally:
        dev = sim.stop()
    assert arm.returncode == 0, arm.stderr[-3000:]
    meta = load_session(tmp_path / "arm").meta
    assert meta["summary"]["end_reason"] == "source ended" and meta["counters"]["event_enabled"] >= 1
    if link == "uart":
        assert dev.get("state") == 0                # DISABLE reached the device
    else:
        assert dev.get("motor_mode") == 0 and dev["commands"] > 20   # the motor left MIT mode at the end

    sim = simulator(tmp_path / "sim-x86", link, sim_opts)
    try:
        x86 = run_rt(rt_exe, rt_env, *args, "--sink", sim.sink_spec, "--log", tmp_path / "x86")
    finally:
        sim.stop()
    assert x86.returncode == 0, x86.stderr[-3000:]

    mine, theirs = _sent(tmp_path / "arm"), _sent(tmp_path / "x86")
    common = sorted(set(mine) & set(theirs))
    assert len(common) >= 20 and len(common) >= 0.8 * min(len(mine), len(theirs)), (len(mine), len(theirs))
    diff = np.abs(np.array([mine[s] - theirs[s] for s in common]))
    assert diff.max() < 1e-3, (diff.max(), common[int(np.argmax(diff))])
