"""The device's watchdog, measured on its own clock under fault injection (issue 17, item 5).

Over many trials per fault (the host falls silent; every frame is corrupted; every frame is
delayed past the watchdog), the time from the last valid target's receipt (the simulator's target
log, device clock) to the device's safe state (UART: the firmware's ACTIVE -> SAFE transition;
CAN: the MIT actuator's command timeout, zero torque) is collected and printed; run with `-s` to
see the figures docs/protocol.md reports. The test asserts only the protocol's bound on the
device's clock: more than the watchdog, at most the watchdog plus one 1 ms controller tick. How
fast the machine is does not enter: waits are for conditions, and every time compared is a
device time stamp.
"""
import random
import time

import pytest

from gaitcast_sim import Simulator
from gaitcast.link import open_link

TRIALS = 8        # per fault and link
FAULTS = ("silence", "corruption", "delay")
TICK_US = 1000


def _inject(sim, fault: str, on: bool) -> None:
    if fault == "corruption":
        sim.faults.corrupt_rate = 1.0 if on else 0.0
    elif fault == "delay":
        sim.faults.latency_ms = 400.0 if on else 0.0


def _drive_until(link, cond, fault, rng, timeout_s=3.0):
    """Targets every 5 ms (not during silence) until cond() holds."""
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        if fault != "silence":
            link.send_target(30.0 + rng.uniform(-2, 2))
        link.poll()
        time.sleep(0.005)
    return cond()


def _trip_latencies(trips_us, rx_us):
    """For each trip (device time), the time since the last target received before it."""
    out = []
    for t in trips_us:
        before = [(t - r) & 0xFFFFFFFF for r in rx_us if ((t - r) & 0xFFFFFFFF) < 1 << 31]
        if before:
            out.append(min(before))
    return out


def _report(name, lat_us, bound_us):
    lat_ms = sorted(x / 1000 for x in lat_us)
    print(f"\nwatchdog {name}: {len(lat_ms)} trips, min {lat_ms[0]:.3f} ms, median "
          f"{lat_ms[len(lat_ms) // 2]:.3f} ms, worst {lat_ms[-1]:.3f} ms (bound {bound_us / 1000:g} ms)")


@pytest.mark.parametrize("fault", FAULTS)
def test_uart_device_goes_safe_within_the_watchdog_plus_one_tick(tmp_path, fault):
    rng = random.Random(17)
    path = str(tmp_path / "exo")
    with Simulator("uart", pty_link=path, start_angle_deg=30.0) as sim:
        with open_link(f"uart:{path}") as link:
            wd_us = link.get_config().watchdog_ms * 1000
            for _ in range(TRIALS):
                link.clear_faults()
                link.enable()
                n0 = sum(1 for _, _, new, _ in sim.transitions if new == 2)
                for _ in range(rng.randint(4, 12)):          # a stretch of valid targets
                    link.send_target(30.0)
                    time.sleep(0.005)
                link.poll()
                _inject(sim, fault, True)
                tripped = _drive_until(link, lambda: sum(1 for _, _, new, _ in sim.transitions
                                                         if new == 2) > n0, fault, rng)
                _inject(sim, fault, False)
                assert tripped, f"no SAFE within 3 s under {fault}"
                if fault == "delay":       # let the delayed frames land before the next ENABLE
                    time.sleep(0.45)
        trips = [t for t, _, new, _ in sim.transitions if new == 2]
        rx = [r["t_rx_us"] for r in sim.targets.records]
    lat = _trip_latencies(trips, rx)
    assert len(lat) >= TRIALS
    _report(f"uart/{fault}", lat, wd_us + TICK_US)
    assert all(wd_us < x <= wd_us + TICK_US for x in lat), sorted(lat)[-3:]


@pytest.mark.parametrize("fault", FAULTS)
def test_can_motor_goes_limp_within_its_timeout_plus_one_tick(fault):
    rng = random.Random(18)
    with Simulator("can", interface="virtual", channel=f"wd-{fault}", start_angle_deg=30.0) as sim:
        timeout_us = sim.actuator.timeout_us
        with open_link(f"can:virtual:wd-{fault}") as link:
            trips = []
            for _ in range(TRIALS):
                link.clear_faults()
                link.enable()
                n0 = sim.actuator.timeouts
                for _ in range(rng.randint(4, 12)):
                    link.send_target(30.0)
                    time.sleep(0.005)
                    link.poll()
                _inject(sim, fault, True)
                tripped = _drive_until(link, lambda: sim.actuator.timeouts > n0, fault, rng)
                _inject(sim, fault, False)
                assert tripped, f"no motor timeout within 3 s under {fault}"
                trips.append(sim.actuator.timed_out_at_us)
                if fault == "delay":
                    time.sleep(0.45)
        rx = [r["t_rx_us"] for r in sim.targets.records]
    lat = _trip_latencies(trips, rx)
    assert len(lat) == TRIALS
    _report(f"can/{fault}", lat, timeout_us + TICK_US)
    assert all(timeout_us < x <= timeout_us + TICK_US for x in lat), sorted(lat)[-3:]
