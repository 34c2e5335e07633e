"""Host time for latency bookkeeping: CLOCK_MONOTONIC in integer microseconds.

The simulator stamps TELEMETRY with the same clock modulo 2^32, so on one machine a device time is
comparable with a host time once it is unwrapped against a nearby host reading.
"""
from __future__ import annotations

import time

WRAP = 1 << 32


def now_us() -> int:
    """CLOCK_MONOTONIC in µs (time.monotonic_ns uses CLOCK_MONOTONIC on Linux)."""
    return time.monotonic_ns() // 1000


def unwrap32(device_us: int, near_host_us: int) -> int:
    """The full 64-bit host-clock value of a 32-bit device time that lies within ±35 min of
    `near_host_us` (half the 2^32 µs wrap)."""
    low = near_host_us % WRAP
    delta = (int(device_us) - low + WRAP // 2) % WRAP - WRAP // 2
    return near_host_us + delta


def sleep_until_us(deadline_us: int) -> None:
    """Sleep to an absolute monotonic deadline. Deadlines are absolute, so a sleep's overshoot
    (tens of µs on Linux) never accumulates. No spinning: a spinning Python thread holds the GIL
    the runtime loop's sink needs."""
    while True:
        left = deadline_us - now_us()
        if left <= 0:
            return
        time.sleep(left / 1e6)
