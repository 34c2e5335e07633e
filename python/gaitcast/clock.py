"""The clocks, one per meaning. Both read CLOCK_MONOTONIC (time.monotonic_ns on Linux):

- `host_us()`: 64-bit microseconds, the host's latency bookkeeping (session rows, sources).
- `wire_us()`: the same clock modulo 2^32, the time base the host and the device share on the wire
  (TELEMETRY's t_rx, SET_TARGET's t_emg, the simulator's own stamps). `unwrap32` turns a wire time
  back into host time against a nearby host reading; `wire_diff_us` subtracts two wire times.
"""
from __future__ import annotations

import time

WRAP = 1 << 32


def host_us() -> int:
    """CLOCK_MONOTONIC in µs."""
    return time.monotonic_ns() // 1000


def wire_us() -> int:
    """CLOCK_MONOTONIC in µs modulo 2^32: the time base shared with the device."""
    return (time.monotonic_ns() // 1000) & 0xFFFFFFFF


def wire_diff_us(later: int, earlier: int) -> int:
    """later - earlier on the 32-bit wrapping clock, as a signed number."""
    d = (later - earlier) & 0xFFFFFFFF
    return d - WRAP if d >= 1 << 31 else d


def unwrap32(device_us: int, near_host_us: int) -> int:
    """The full 64-bit host-clock value of a 32-bit wire time that lies within ±35 min of
    `near_host_us` (half the 2^32 µs wrap)."""
    low = near_host_us % WRAP
    delta = (int(device_us) - low + WRAP // 2) % WRAP - WRAP // 2
    return near_host_us + delta


def sleep_until_us(deadline_us: int) -> None:
    """Sleep to an absolute host-clock deadline. Deadlines are absolute, so a sleep's overshoot
    (tens of µs on Linux) never accumulates. No spinning: a spinning Python thread holds the GIL
    the runtime loop's sink needs."""
    while True:
        left = deadline_us - host_us()
        if left <= 0:
            return
        time.sleep(left / 1e6)
