"""gaitcast-rt over CAN (MIT mode through an slcan adapter) against the simulated actuator on a pty,
in both profiles: latency bookkeeping, safety limits, the device's answers and the candump log."""
import json
import shutil

import numpy as np
import pytest

from rt_util import BUNDLE, recording_csv, run_rt, simulator
from test_rt_uart import check_bookkeeping_and_limits
from gaitcast.online.session_log import load_session


@pytest.mark.parametrize("profile", ["legacy", "cubemars_v3"])
def test_slcan_end_to_end(tmp_path, rt_exe, rt_env, profile):
    rec = recording_csv(tmp_path / "data")
    sim = simulator(tmp_path / "sim", "can", ["--profile", profile])
    try:
        r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                   "--link-option", f"profile={profile}", "--device-log", sim.target_log,
                   "--log", tmp_path / "s", "--quiet", "--duration", "2.5")
    finally:
        dev = sim.stop()
    assert r.returncode == 0, r.stderr
    log = load_session(tmp_path / "s")
    check_bookkeeping_and_limits(log)
    c = log.columns
    sent = c["action"] == "sent"
    # The actuator answered (measured angle, from MIT replies matched first in, first out) and
    # applied the commands (its target log, matched in time order).
    assert np.isfinite(c["measured_deg"][sent]).mean() > 0.9
    assert np.isfinite(c["t_apply_us"][sent]).mean() > 0.9
    enabled = [e for e in log.meta["events"] if e["kind"] == "enabled"]
    assert enabled and enabled[0]["seed_from"] == "enable reply"      # seeded from the ENTER reply
    lines = (tmp_path / "s" / "can.log").read_text().splitlines()
    assert sum(ln.endswith(" T") for ln in lines) >= sent.sum() and sum(ln.endswith(" R") for ln in lines) >= sent.sum()
    ext = profile == "cubemars_v3"
    cmd = [ln.split()[2].split("#")[0] for ln in lines if ln.endswith(" T")]
    assert all(len(i) == (8 if ext else 3) for i in cmd)              # extended IDs in cubemars_v3
    assert dev.get("frames_rx", dev.get("rx_frames", 1)) != 0


def _narrow_bundle(tmp_path, lo=10.0, hi=40.0, rate=100.0):
    """The fixture bundle with limits narrower than the firmware core's defaults (-5..120 deg,
    600 deg/s): the manifest's safety block is not hashed (its model files are)."""
    bundle = tmp_path / "narrow"
    shutil.copytree(BUNDLE, bundle)
    man = json.loads((bundle / "manifest.json").read_text())
    man["safety"].update(min_angle_deg=lo, max_angle_deg=hi, max_rate_deg_s=rate)
    (bundle / "manifest.json").write_text(json.dumps(man, indent=2))
    return bundle


def _bus_targets(can_log, profile):
    """The knee angles of every MIT command on the bus (candump log), unpacked as the motor does."""
    from gaitcast.link import mit

    r = mit.motor_range("AK80-9")
    out = []
    for ln in can_log.read_text().splitlines():
        if not ln.endswith(" T"):
            continue
        data = bytes.fromhex(ln.split()[2].split("#")[1])
        if data[:7] == b"\xff" * 7:          # enter / exit / zero commands, not a target
            continue
        p, _, kp, _, _ = mit.unpack_command(profile, r, data)
        if kp > 0:                           # zero-gain probes carry no target
            out.append(np.degrees(p))        # gear ratio 1, offset 0
    return np.array(out)


def test_can_holds_the_bundles_limits_host_side(tmp_path, rt_exe, rt_env):
    profile = "legacy"
    bundle = _narrow_bundle(tmp_path)
    rec = recording_csv(tmp_path / "data")
    sim = simulator(tmp_path / "sim", "can", ["--profile", profile, "--start-angle", "20"])
    try:
        r = run_rt(rt_exe, rt_env, "--bundle", bundle, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                   "--link-option", f"profile={profile}", "--log", tmp_path / "s", "--quiet", "--duration", "2.5")
    finally:
        sim.stop()
    assert r.returncode == 0, r.stderr
    log = load_session(tmp_path / "s")
    pf = log.meta["preflight"]
    want = {"min_angle_deg": 10.0, "max_angle_deg": 40.0, "max_rate_deg_s": 100.0}
    assert pf["limits"] == want and pf["device_limits"] == want      # what the link holds, not the defaults
    assert pf["motor_knee_range_deg"][0] <= 10 and pf["motor_knee_range_deg"][1] >= 40
    assert abs(pf["first_angle_deg"] - 20.0) < 0.5
    a = _bus_targets(tmp_path / "s" / "can.log", profile)
    assert a.size >= 20
    tol = 0.01                               # the MIT position field's resolution, in degrees (16 bits over 25 rad)
    assert a.min() >= 10.0 - tol and a.max() <= 40.0 + tol, (a.min(), a.max())
    assert (np.abs(np.diff(a)) <= 100.0 * 0.05 + 0.5).all()  # one period's step at 100 deg/s (+ timing slack)


def test_can_refuses_a_joint_outside_the_bundles_limits(tmp_path, rt_exe, rt_env):
    """80 deg is inside the firmware defaults (-5..120) but outside the bundle's 10..40 (+2 deg
    ENABLE margin): refused before anything is enabled, as gaitcast run's preflight does."""
    bundle = _narrow_bundle(tmp_path)
    rec = recording_csv(tmp_path / "data")
    sim = simulator(tmp_path / "sim", "can", ["--start-angle", "80"])
    try:
        r = run_rt(rt_exe, rt_env, "--bundle", bundle, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                   "--log", tmp_path / "s", "--quiet", "--duration", "1")
    finally:
        sim.stop()
    assert r.returncode == 3, r.stderr
    assert "first measured angle 80.0 deg lies outside the limits 10..40" in r.stderr, r.stderr
    assert "nothing was enabled" in r.stderr
