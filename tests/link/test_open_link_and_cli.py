"""open_link specs, the none link, the gaitcast-sim command line and a subprocess simulator."""
import json
import subprocess
import sys

import pytest

from gaitcast.errors import ConfigError
from gaitcast.link import LinkError, open_link
from gaitcast.link import protocol as P


@pytest.mark.parametrize("spec,msg", [
    ("", "empty"), ("uart:", "lacks the port"), ("uart:/dev/x@fast", "not a number"),
    ("can:slcan", "lacks the port"), ("can:socketcan:", "lacks the channel"),
    ("can:pcan:0", "not supported"), ("tcp:1.2.3.4", "unknown link kind"), ("none:x", "no port"),
])
def test_bad_specs_name_the_fix(spec, msg):
    with pytest.raises(ConfigError, match=msg):
        open_link(spec)


def test_missing_serial_port_is_a_link_error(tmp_path):
    with pytest.raises(LinkError, match="cannot open serial port"):
        open_link(f"uart:{tmp_path}/nothing@921600")


def test_none_link():
    with open_link("none") as link:
        link.enable()
        assert link.send_target(10.0) == 1 and link.poll() == []
        assert link.set_config(watchdog_ms=200).watchdog_ms == 200
        assert link.stats.sent == 1


def test_python_m_gaitcast_sim_uart_subprocess(tmp_path):
    from gaitcast_sim.simulator import SpawnedSimulator

    path, summary = str(tmp_path / "exo"), tmp_path / "summary.json"
    sim = SpawnedSimulator(["uart", "--pty-link", path, "--summary-json", str(summary)], path)
    try:
        with open_link(f"uart:{path}") as link:
            link.enable()
            link.send_target(12.0)
            for _ in range(200):
                if link.poll():
                    break
                import time
                time.sleep(0.005)
            assert link.stats.received == 2
    finally:
        out, err = sim.stop()
    assert sim.proc.returncode == 0, err
    assert "gaitcast-sim summary" in out
    s = json.loads(summary.read_text())
    assert s["targets_accepted"] == 1 and s["rx_ok"] == 2


def test_cli_bad_arguments_exit_2_with_a_message():
    r = subprocess.run([sys.executable, "-m", "gaitcast_sim", "uart", "--silence", "abc"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "START_S:DURATION_S" in r.stderr
    r = subprocess.run([sys.executable, "-m", "gaitcast_sim", "can", "--interface", "virtual",
                        "--motor", "AK1-1", "--duration", "0.1"], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 2 and "AK80-9" in r.stderr


def test_cli_can_duration_and_candump(tmp_path):
    log = tmp_path / "can.log"
    r = subprocess.run([sys.executable, "-m", "gaitcast_sim", "can", "--interface", "slcan",
                        "--pty-link", str(tmp_path / "s"), "--duration", "0.3",
                        "--candump-log", str(log), "--realtime"], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, r.stderr
    assert "real-time scheduling" in r.stderr  # granted, or refused with the reason
    assert "gaitcast-sim summary" in r.stdout and log.exists()


def test_sigterm_stops_cleanly_with_a_summary(tmp_path):
    import signal

    from gaitcast_sim.simulator import SpawnedSimulator

    path = str(tmp_path / "exo")
    sim = SpawnedSimulator(["uart", "--pty-link", path], path)
    sim.proc.send_signal(signal.SIGTERM)
    out, err = sim.proc.communicate(timeout=10)
    assert sim.proc.returncode == 0, err
    assert "gaitcast-sim summary (uart" in out and "watchdog trips 0" in out
    assert not (tmp_path / "exo").exists()  # the symlink is removed at exit


def test_simulator_on_an_existing_serial_port_via_socat(tmp_path):
    import shutil

    from gaitcast_sim import Simulator
    from linktest_util import wait_for

    socat = shutil.which("socat")
    if socat is None:
        pytest.skip("socat not installed (scripts/setup.sh installs it): needed for a linked pty pair")
    a, b = tmp_path / "dev-a", tmp_path / "dev-b"
    proc = subprocess.Popen([socat, f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
                            stderr=subprocess.DEVNULL)
    try:
        assert wait_for(lambda: a.exists() and b.exists(), 5.0, 0.01)
        with Simulator("uart", port=str(a)), open_link(f"uart:{b}") as link:
            assert link.enable().state == P.ACTIVE
            link.send_target(11.0)
            assert wait_for(link.poll, 2.0)
    finally:
        proc.terminate()
        proc.wait(5)


def test_cli_fault_injection_and_status_line(tmp_path):
    import time

    from gaitcast_sim.simulator import SpawnedSimulator

    path, summary = str(tmp_path / "exo"), tmp_path / "s.json"
    sim = SpawnedSimulator(["uart", "--pty-link", path, "--drop-rate", "0.3", "--duplicate-rate",
                            "0.3", "--corrupt-rate", "0.02", "--seed", "5", "--status",
                            "--summary-json", str(summary)], path)
    try:
        with open_link(f"uart:{path}", timeout_s=0.1) as link:
            for _ in range(30):
                try:
                    link.enable()
                    break
                except LinkError:
                    pass
            for _ in range(100):
                link.send_target(20.0)
                link.poll()
                time.sleep(0.003)
            time.sleep(1.1)  # the status line is written once a second
    finally:
        out, err = sim.stop()
    assert sim.proc.returncode == 0, err
    assert "[uart]" in err  # the live status line
    injected = json.loads(summary.read_text())["faults_injected"]
    assert injected["dropped"] > 0 and injected["duplicated"] > 0 and injected["corrupted_bytes"] > 0
    assert "faults injected" in out
