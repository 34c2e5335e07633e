"""gaitcast-rt over CAN (MIT mode through an slcan adapter) against the simulated actuator on a pty,
in both profiles: latency bookkeeping, safety limits, the device's answers and the candump log."""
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
