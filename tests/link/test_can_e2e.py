"""CAN in MIT mode: host link against the simulated actuator on virtual, slcan (pty), socketcan."""
import time

import pytest

from gaitcast_sim import Simulator
from gaitcast.errors import ConfigError
from gaitcast.link import LinkError, open_link
from gaitcast.link import protocol as P
from linktest_util import wait_for


def drive(link, n, angle, period_s=0.005):
    got = []
    for _ in range(n):
        link.send_target(angle)
        got += link.poll()
        time.sleep(period_s)
    wait_for(lambda: got.extend(link.poll()) or len(got) >= n, 1.0)
    return got


@pytest.mark.parametrize("profile", ["legacy", "cubemars_v3"])
def test_virtual_bus_tracks_through_gear_ratio_and_offset(profile):
    opts = dict(profile=profile, motor="AK80-9", motor_id=3, gear_ratio=2.0, offset_rad=0.25)
    with Simulator("can", interface="virtual", channel=f"t-{profile}", start_angle_deg=20.0,
                   **opts) as sim:
        with open_link(f"can:virtual:t-{profile}", **opts) as link:
            assert link.enable().state == P.ACTIVE
            tel = drive(link, 80, 35.0)
            assert [t.seq for t in tel] == list(range(1, 81))
            assert all(t.t_rx_us is None and t.latency_us >= 0 for t in tel)
            # The reported knee angle comes back through the same mapping.
            assert tel[-1].angle_deg == pytest.approx(sim.actuator.angle_deg, abs=0.5)
            assert sim.actuator.angle_deg == pytest.approx(35.0, abs=3.0)
            link.disable()
            assert sim.actuator.motor_mode == 0


@pytest.mark.parametrize("profile", ["legacy", "cubemars_v3"])
def test_slcan_pty_adapter_and_candump_log(tmp_path, profile):
    path, log = str(tmp_path / "slcan"), tmp_path / "traffic.log"
    with Simulator("can", interface="slcan", pty_link=path, candump_log=str(log),
                   profile=profile) as sim:
        with open_link(f"can:slcan:{path}", profile=profile) as link:
            assert link.enable().state == P.ACTIVE
            tel = drive(link, 20, 15.0)
            assert len(tel) == 20
            assert sim.summary()["slcan_errors"] == 0
    lines = log.read_text().splitlines()
    assert len(lines) >= 42  # enter + 20 commands, each with its reply
    assert lines[0].startswith("(") and " can0 " in lines[0] and "#" in lines[0]


def test_slcan_adapter_answers_adapter_commands(tmp_path):
    import serial

    path = str(tmp_path / "slcan")
    with Simulator("can", interface="slcan", pty_link=path):
        s = serial.Serial(path, timeout=0.5)
        for cmd, want in ((b"V\r", b"V1013\r"), (b"N\r", b"NGC01\r"), (b"S8\r", b"\r"),
                          (b"t0018" + b"00" * 8 + b"\r", b"\a"),  # channel closed
                          (b"O\r", b"\r"), (b"S6\r", b"\a"),     # no bitrate change while open
                          (b"Q\r", b"\a"), (b"C\r", b"\r")):
            s.write(cmd)
            assert s.read(len(want)) == want, cmd
        s.close()


def test_motor_timeout_zeroes_torque_and_host_goes_safe():
    with Simulator("can", interface="virtual", channel="t-wd", motor_timeout_ms=50) as sim:
        with open_link("can:virtual:t-wd") as link:
            link.set_config(watchdog_ms=100)
            link.enable()
            drive(link, 5, 30.0)
            assert wait_for(lambda: sim.actuator.timeouts == 1, 1.0)
            assert sim.actuator.torque_nm == 0.0
            # A silent device: targets get no answer and the host's watchdog goes SAFE.
            sim.faults.silences.append((time.monotonic() - sim.started_at, 10.0))
            link.send_target(30.0)
            assert wait_for(lambda: (link.poll(), link._state)[1] == P.SAFE, 1.0)
            assert link._faults & P.FAULT_WATCHDOG
            with pytest.raises(LinkError, match="no answer"):
                link.get_status()  # the blocking query finds the device silent too
            with pytest.raises(LinkError, match="clear_faults"):
                link.enable()


def test_host_pause_longer_than_watchdog_needs_clear_and_enable():
    with Simulator("can", interface="virtual", channel="t-pause", start_angle_deg=40.0) as sim:
        with open_link("can:virtual:t-pause") as link:
            link.set_config(watchdog_ms=50)
            link.enable()
            drive(link, 3, 40.0)
            sent = link.stats.sent
            assert wait_for(lambda: (link.poll(), link._state)[1] == P.SAFE, 1.0)  # host paused
            link.send_target(40.0)
            assert link.stats.sent == sent  # not sent: the motor is limp, the command is stale
            assert link.stats.errors["nack_3"] == 1
            link.clear_faults()
            assert link.enable().state == P.ACTIVE
            assert link._last_cmd_angle == pytest.approx(sim.actuator.angle_deg, abs=0.1)


def test_can_host_limits_and_rate_limit():
    with Simulator("can", interface="virtual", channel="t-lim", start_angle_deg=10.0):
        with open_link("can:virtual:t-lim") as link:
            link.enable()
            with pytest.raises(LinkError, match="IDLE only"):
                link.set_config(watchdog_ms=200)
            link.disable()
            link.set_config(max_angle_deg=60.0, max_rate_dps=100.0)
            link.enable()
            tel = drive(link, 3, 90.0)
            assert all(t.faults & P.FAULT_JOINT_CLAMP and t.faults & P.FAULT_RATE_CLAMP for t in tel)
            assert link._last_cmd_angle < 10.0 + 100.0 * 0.2  # rate-limited from 10 deg


def test_can_over_temperature():
    with Simulator("can", interface="virtual", channel="t-hot", faults={"temp_rise": (0.0, 70.0)}) as sim:
        assert wait_for(lambda: sim.actuator.temperature_c > 80.0, 1.0)
        with open_link("can:virtual:t-hot") as link:
            with pytest.raises(LinkError, match="over-temperature"):
                link.enable()
            assert link.get_status().faults & P.FAULT_OVER_TEMP


def test_socketcan_skips_cleanly_without_vcan():
    import can
    try:
        bus = can.Bus(interface="socketcan", channel="vcan0")
    except (OSError, can.CanError, ImportError) as exc:
        pytest.skip(f"no SocketCAN vcan0 on this machine ({exc}); create one with "
                    "`ip link add dev vcan0 type vcan && ip link set up vcan0`")
    bus.shutdown()
    with Simulator("can", interface="socketcan", channel="vcan0"):
        with open_link("can:socketcan:vcan0") as link:
            assert link.enable().state == P.ACTIVE
            assert len(drive(link, 5, 20.0)) == 5


def test_can_errors_name_the_fix():
    with pytest.raises(ConfigError, match="profile"):
        open_link("can:virtual:x", profile="mit9")
    with pytest.raises(ConfigError, match="Kp"):
        open_link("can:virtual:x", kp=900.0)
    with pytest.raises(LinkError, match="no answer from motor 5"):
        with open_link("can:virtual:nobody", motor_id=5, timeout_s=0.05) as link:
            link.enable()
