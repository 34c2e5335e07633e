"""End to end over a pseudo-terminal: the host link (pyserial) against the simulator thread."""
import os
import time

import pytest

from gaitcast.link import LinkError
from gaitcast.link import protocol as P
from linktest_util import wait_for


def stream_targets(link, n, angle=lambda i: 30.0, period_s=0.005, settle_s=1.0):
    got = []
    for i in range(n):
        link.send_target(angle(i))
        got += link.poll()
        time.sleep(period_s)
    wait_for(lambda: got.extend(link.poll()) or len(got) >= n, settle_s)
    return got


def test_enable_targets_telemetry_and_device_log(uart_sim, pty_path, link_for):
    sim = uart_sim(start_angle_deg=20.0)
    link = link_for(f"uart:{pty_path}")
    assert link.get_status().state == P.IDLE
    assert link.ping() < 0.5
    assert link.enable().state == P.ACTIVE
    tel = stream_targets(link, 40, angle=lambda i: 20.0 + 0.2 * i)
    assert [t.seq for t in tel] == list(range(1, 41))
    assert all(t.state == P.ACTIVE and t.t_rx_us is not None for t in tel)
    assert all(0 <= t.latency_us < 200_000 for t in tel)  # one-way on the shared clock
    assert tel[-1].latency_us == (tel[-1].t_rx_us - link.last_send_us) & 0xFFFFFFFF
    assert link.stats.sent == 43 and link.stats.received == 43 and not link.stats.errors
    assert not link.stats.is_silent(0.5)
    # The device log has receive and apply times for every target, apply after receive.
    recs = sim.targets.records
    assert [r["seq"] for r in recs] == list(range(1, 41))
    applied = [r for r in recs if r["t_apply_us"] is not None]
    assert len(applied) >= 30
    assert all(0 <= (r["t_apply_us"] - r["t_rx_us"]) & 0xFFFFFFFF <= 20_000 for r in applied)
    assert abs(sim.device.angle_deg - 27.8) < 5.0  # the joint followed the targets


def test_watchdog_trips_within_watchdog_ms_plus_5ms(uart_sim, pty_path, link_for):
    sim = uart_sim()
    link = link_for(f"uart:{pty_path}")
    link.set_config(watchdog_ms=100)
    link.enable()
    stream_targets(link, 5)
    last_rx = sim.targets.records[-1]["t_rx_us"]
    assert wait_for(lambda: link.get_status().state == P.SAFE, 2.0)
    # Device time stamps: the controller tick that tripped, against the last target's receipt.
    t_trip, old, new, _ = [e for e in sim.transitions if e[2] == P.SAFE][0]
    assert old == P.ACTIVE
    dt_ms = ((t_trip - last_rx) & 0xFFFFFFFF) / 1000
    assert 100.0 < dt_ms <= 105.0
    assert len(sim.watchdog_notice_ms) == 1  # how late the loop saw it is reported, not judged
    status = link.get_status()
    assert status.faults & P.FAULT_WATCHDOG


def test_recovery_only_by_clear_faults_then_enable_without_jump(uart_sim, pty_path, link_for):
    sim = uart_sim(start_angle_deg=30.0)
    link = link_for(f"uart:{pty_path}")
    link.enable()
    stream_targets(link, 3, angle=lambda i: 30.0)
    assert wait_for(lambda: link.get_status().state == P.SAFE, 2.0)
    with pytest.raises(LinkError, match="not enabled"):
        link.enable()
    assert link.disable().state == P.SAFE  # DISABLE does not leave SAFE either
    assert link.clear_faults().state == P.IDLE
    assert link.enable().state == P.ACTIVE
    tel = stream_targets(link, 4, angle=lambda i: 100.0, period_s=0.01)
    assert tel[0].faults & P.FAULT_RATE_CLAMP
    # 500 deg/s: after ~40 ms the setpoint is at most ~25 deg from 30 deg, not at 100 deg.
    assert sim.device.setpoint_deg < 30.0 + 500.0 * 0.1


def test_every_nack_reason(uart_sim, pty_path, link_for):
    uart_sim()
    link = link_for(f"uart:{pty_path}")
    fd = link._fd

    def raw(cmd, payload=b""):
        """Write one frame as it is and return the device's answer (NACK or other)."""
        os.write(fd, P.build_frame(cmd, payload))
        replies = []

        def got():
            link._pump()
            replies.extend(link._replies + [(P.TELEMETRY, t) for t in link._telemetry])
            link._replies.clear()
            link._telemetry.clear()
            return replies
        assert wait_for(got, 1.0), "no answer"
        return replies[0][1]

    assert raw(0x33) == P.Nack(0x33, P.NACK_UNKNOWN_CMD)
    assert raw(P.GET_STATUS, b"\x01") == P.Nack(P.GET_STATUS, P.NACK_BAD_LENGTH)
    assert raw(P.SET_TARGET, P.pack_target(1, 0, 10, 0, 0)) == P.Nack(P.SET_TARGET, P.NACK_NOT_ENABLED)
    with pytest.raises(LinkError, match="out of range"):
        link.set_config(min_angle_deg=90.0, max_angle_deg=10.0)
    link.enable()
    with pytest.raises(LinkError, match="not enabled / wrong state"):
        link.set_config(watchdog_ms=300)  # IDLE only
    assert raw(P.SET_TARGET, P.pack_target(500, 0, 10, 0, 0)).__class__ is P.Telemetry
    assert raw(P.SET_TARGET, P.pack_target(499, 0, 10, 0, 0)) == P.Nack(P.SET_TARGET, P.NACK_STALE_SEQ)


def test_joint_limit_clamp_shows_in_telemetry(uart_sim, pty_path, link_for):
    uart_sim(start_angle_deg=115.0)
    link = link_for(f"uart:{pty_path}")
    link.enable()
    tel = stream_targets(link, 3, angle=lambda i: 150.0)
    assert all(t.faults & P.FAULT_JOINT_CLAMP for t in tel)


def test_fault_injection_is_counted_and_survived(uart_sim, pty_path, link_for):
    sim = uart_sim(faults={"drop_rate": 0.15, "corrupt_rate": 0.01, "duplicate_rate": 0.15,
                           "jitter_ms": 2.0, "seed": 3})
    link = link_for(f"uart:{pty_path}", timeout_s=0.1)
    for _ in range(20):  # blocking commands may be lost too: retry as a host would
        try:
            link.enable()
            break
        except LinkError:
            pass
    tel = stream_targets(link, 150, period_s=0.003, settle_s=0.02)
    counts = sim.faults.counts
    assert counts["dropped"] > 0 and counts["duplicated"] > 0 and counts["corrupted_bytes"] > 0
    c = sim.device.counters
    assert c["rx_crc_errors"] + c["rx_frame_errors"] > 0
    assert sim.nack_reasons.get(P.NACK_STALE_SEQ, 0) > 0  # duplicates are refused as stale
    assert link.stats.errors.get("nack_5", 0) > 0
    assert link.stats.errors.get("lost", 0) > 0  # dropped targets, detected by newer telemetry
    assert len(tel) + link.stats.errors["lost"] <= 150
    assert 0 < len(tel) < 150
    # Survived: the device flagged the link errors and kept answering; the host recovers it
    # with the normal commands (retried, as commands can be lost too) and goes on.
    assert any(t.faults & P.FAULT_LINK for t in tel)
    for _ in range(20):
        try:
            link.clear_faults()
            link.enable()
            break
        except LinkError:
            pass
    more = stream_targets(link, 20, period_s=0.003, settle_s=0.2)
    assert more and more[-1].state == P.ACTIVE


def test_silence_trips_watchdog_and_host_sees_silence(uart_sim, pty_path, link_for):
    sim = uart_sim(faults={"silences": [(0.0, 0.5)]})
    link = link_for(f"uart:{pty_path}", timeout_s=0.05)
    with pytest.raises(LinkError, match="no answer"):
        link.get_status()
    assert link.stats.is_silent(0.04)
    assert wait_for(lambda: not sim.faults.silent(time.monotonic() - sim.started_at), 2.0)
    assert link.get_status().state == P.IDLE


def test_over_temperature_faults(uart_sim, pty_path, link_for):
    uart_sim(faults={"temp_rise": (0.0, 80.0)})
    link = link_for(f"uart:{pty_path}")
    assert wait_for(lambda: link.get_status().state == P.FAULT, 2.0)
    assert link.get_status().faults & P.FAULT_OVER_TEMP


def test_disconnect_is_reported(uart_sim, pty_path, link_for):
    uart_sim(faults={"disconnect_after_s": 0.2})
    link = link_for(f"uart:{pty_path}", timeout_s=0.1)
    link.get_status()

    def failed():
        try:
            link.get_status()
            return False
        except LinkError:
            return True
    assert wait_for(failed, 3.0, 0.05)


def test_wire_time_emulation_adds_byte_time(uart_sim, pty_path, link_for):
    uart_sim(wire_time=True, baud=115200)
    link = link_for(f"uart:{pty_path}")
    link.enable()
    tel = stream_targets(link, 20, period_s=0.005)
    # SET_TARGET is 17 bytes: 17 x 10 bits / 115200 baud = 1.48 ms on the wire.
    assert min(t.latency_us for t in tel) >= 1400


def test_frame_log_and_target_log_files(tmp_path, pty_path, link_for):
    from gaitcast_sim import Simulator
    from gaitcast_sim.logs import TargetLog

    fl, tl = tmp_path / "frames.csv", tmp_path / "targets.csv"
    with Simulator("uart", pty_link=pty_path, frame_log=str(fl), target_log=str(tl)):
        link = link_for(f"uart:{pty_path}")
        link.enable()
        stream_targets(link, 5)
        time.sleep(0.01)
    lines = fl.read_text().splitlines()
    assert lines[0] == "t_us,dir,cmd,hex"
    assert sum(",rx,0x10," in x for x in lines) == 5 and sum(",tx,0x90," in x for x in lines) == 5
    recs = TargetLog.read(tl)
    assert [r["seq"] for r in recs] == [1, 2, 3, 4, 5]


def test_clock_offset_estimate_on_a_shared_clock_is_near_zero(uart_sim, pty_path, link_for):
    uart_sim()
    link = link_for(f"uart:{pty_path}")
    # Host and simulator share CLOCK_MONOTONIC: the PING estimate must find (almost) no offset;
    # its error is bounded by half the best round trip.
    assert abs(link.clock_offset_us(samples=8)) < 20_000
