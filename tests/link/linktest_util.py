"""Helpers of the link tests."""
import time


def wait_for(cond, timeout_s=2.0, interval_s=0.001):
    """Poll cond() until it is truthy or the timeout passes; returns its last value."""
    deadline = time.monotonic() + timeout_s
    while True:
        v = cond()
        if v or time.monotonic() > deadline:
            return v
        time.sleep(interval_s)
