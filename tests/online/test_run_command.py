"""`gaitcast run` as a lab runs it: SIGTERM mid-session ends cleanly (DISABLE, log flushed,
summary printed), and a restart sends only targets computed from its own, fresh data."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from session_fixtures import BUNDLE, bundle_recording, need_runtime, save_recording
from gaitcast.clock import WRAP, host_us
from gaitcast.online.session_log import load_session


def _gaitcast(*args):
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    return subprocess.Popen([sys.executable, "-m", "gaitcast", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def test_sigterm_then_restart(tmp_path):
    need_runtime()
    from gaitcast.link import open_link
    from gaitcast.online.device_log import read_target_log
    from gaitcast.apps.simulator import SimOptions, SimulatorProcess

    data = save_recording(bundle_recording(repeats=2), tmp_path / "data")
    sim = SimulatorProcess(tmp_path / "sim", SimOptions(link="uart"))
    try:
        common = ["--bundle", str(BUNDLE), "--source", f"replay:{data}", "--sink", sim.sink_spec,
                  "--device-log", str(sim.target_log), "--quiet"]
        p = _gaitcast("run", *common, "--log", str(tmp_path / "s1"))
        # SIGTERM once targets flow (the log's rows), not after a fixed delay: start-up under load
        # can take longer than any fixed delay.
        csv_path, t_end = tmp_path / "s1" / "session.csv", time.monotonic() + 60
        while time.monotonic() < t_end and p.poll() is None:
            if csv_path.exists() and len(csv_path.read_text().splitlines()) > 10:
                break
            time.sleep(0.1)
        assert p.poll() is None, p.communicate()[1]
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=30)
        assert p.returncode == 0, err
        assert "session:" in out and "end-to-end latency" in out
        meta = json.loads((tmp_path / "s1" / "session.json").read_text())
        assert meta["summary"]["end_reason"] == "stopped by signal"
        sm = meta["summary"]
        assert len(load_session(tmp_path / "s1")) == sm["targets_sent"] + sm["stale"] + sm["targets_held"] + \
            sm["not_sent_safe"] > 0
        # The device was left disabled (IDLE), not tracking a last target.
        link = open_link(sim.sink_spec)
        assert link.get_status().state == 0
        link.close()
    finally:
        dev = sim.stop()
    assert dev.get("state") == 0
    # The restart talks to a fresh device: the disabled knee of the first one coasts on and may
    # rest outside this bundle's 0..70 deg, where the firmware rightly refuses ENABLE (NACK 4).
    sim = SimulatorProcess(tmp_path / "sim2", SimOptions(link="uart"))
    try:
        common = ["--bundle", str(BUNDLE), "--source", f"replay:{data}", "--sink", sim.sink_spec,
                  "--device-log", str(sim.target_log), "--quiet"]
        t_restart = host_us()
        p = _gaitcast("run", *common, "--log", str(tmp_path / "s2"), "--duration", "1.5")
        out, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
    finally:
        dev = sim.stop()
    assert dev.get("state") == 0
    recs = read_target_log(sim.target_log)
    second = [r for r in recs if (r["t_rx_us"] - t_restart) % WRAP < WRAP // 2]
    assert len(second) >= 20
    # Every target of the restarted session came from data that arrived in that session, at most
    # about one period before the device received it: nothing stale from the first run.
    age_ms = np.array([((r["t_rx_us"] - r["t_emg_us"]) % WRAP) / 1000 for r in second])
    born_ms = np.array([((r["t_emg_us"] - t_restart) % WRAP) / 1000 for r in second])
    assert np.all(born_ms < 60_000) and np.all(age_ms < 60)


def test_run_over_can_writes_the_candump_log_and_report(tmp_path):
    need_runtime()
    from gaitcast.apps.simulator import SimOptions, SimulatorProcess

    data = save_recording(bundle_recording(), tmp_path / "data")
    sim = SimulatorProcess(tmp_path / "sim", SimOptions(link="can"))
    try:
        p = _gaitcast("run", "--bundle", str(BUNDLE), "--source", f"replay:{data}", "--sink", sim.sink_spec,
                      "--device-log", str(sim.target_log), "--quiet", "--duration", "1.5", "--report",
                      "--log", str(tmp_path / "s"))
        out, err = p.communicate(timeout=60)
    finally:
        sim.stop()
    assert p.returncode == 0, err
    log = load_session(tmp_path / "s")
    sent = int((log.columns["action"] == "sent").sum())
    assert sent >= 15
    lines = (tmp_path / "s" / "can.log").read_text().splitlines()
    # candump format: "(timestamp) can0 ID#DATA T|R"; one command and one reply per target at least.
    assert sum(ln.endswith(" T") for ln in lines) >= sent and sum(ln.endswith(" R") for ln in lines) >= sent
    assert all(ln.startswith("(") and " can0 " in ln and "#" in ln for ln in lines)
    assert (tmp_path / "s" / "report.md").is_file() and (tmp_path / "s" / "latency.png").is_file()
    assert np.isfinite(log.columns["t_apply_us"]).sum() >= sent * 0.9


def test_run_over_the_virtual_can_bus_starts_its_simulator_in_process(tmp_path):
    # python-can's virtual bus exists inside one process only: `--sink can:virtual` runs the
    # simulated actuator there, and every target is answered and applied by it.
    need_runtime()
    data = save_recording(bundle_recording(), tmp_path / "data")
    p = _gaitcast("run", "--bundle", str(BUNDLE), "--source", f"replay:{data}", "--sink", "can:virtual:t-run",
                  "--quiet", "--duration", "1.5", "--log", str(tmp_path / "s"))
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert "in-process" in out
    log = load_session(tmp_path / "s")
    sent = log.columns["action"] == "sent"
    assert sent.sum() >= 15
    assert np.isfinite(log.columns["measured_deg"][sent]).mean() > 0.9      # the actuator answered
    assert np.isfinite(log.columns["t_apply_us"][sent]).mean() > 0.9        # and applied (its log merged)
    assert (tmp_path / "s" / "device" / "device_targets.csv").is_file()
    assert log.meta["summary"]["counters"].get("event_enabled") == 1
