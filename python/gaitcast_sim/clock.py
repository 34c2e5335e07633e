"""The shared time base: CLOCK_MONOTONIC microseconds modulo 2^32 (the host uses the same)."""
import time


def now_us() -> int:
    return (time.monotonic_ns() // 1000) & 0xFFFFFFFF


def elapsed_us(later: int, earlier: int) -> int:
    """later - earlier on the 32-bit wrapping clock, as a signed number."""
    d = (later - earlier) & 0xFFFFFFFF
    return d - (1 << 32) if d >= 1 << 31 else d
