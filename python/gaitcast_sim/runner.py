"""The simulator's event loop shared by the UART and CAN front ends.

One thread waits on the link's file descriptor (select) with a timeout that ends at the next 1 kHz
controller tick or the next scheduled delivery, so received bytes are handled as they arrive and
the firmware's watchdog is checked every millisecond. Delayed deliveries (fault latency, wire time)
wait in a heap keyed by due time.
"""
from __future__ import annotations

import heapq
import itertools
import os
import select
import sys
import threading
import time

from gaitcast.clock import wire_us
from gaitcast_sim.faults import Faults


class Runner:
    name = "sim"

    def __init__(self, faults: Faults | None = None, duration_s: float | None = None,
                 status_line: bool = False) -> None:
        self.faults = faults or Faults()
        self.duration_s = duration_s
        self.status_line = status_line
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._heap: list = []
        self._counter = itertools.count()
        self._thread: threading.Thread | None = None
        self.started_at = 0.0
        self.error: BaseException | None = None
        self.disconnected = False
        self._temp_done = False
        self.ready = threading.Event()

    # -- subclasses provide
    def fileno(self) -> int | None: ...
    def on_readable(self, t_us: int) -> None: ...
    def tick(self, t_us: int) -> None: ...
    def next_tick_us(self) -> int: ...
    def heat(self, delta_c: float) -> None: ...
    def disconnect(self) -> None: ...
    def status_text(self) -> str: return ""
    def close_link(self) -> None: ...

    def wait(self, timeout_s: float) -> None:
        """Wait up to timeout_s for the link (or a stop request) and handle what arrived."""
        fds = [self._wake_r]
        fd = None if self.disconnected else self.fileno()
        if fd is not None:
            fds.append(fd)
        r, _, _ = select.select(fds, [], [], timeout_s)
        if self._wake_r in r:
            try:
                os.read(self._wake_r, 64)
            except BlockingIOError:
                pass
        if fd is not None and fd in r:
            self.on_readable(wire_us())

    def schedule(self, due_us: int, fn, *args) -> None:
        heapq.heappush(self._heap, (due_us, next(self._counter), fn, args))

    # -- loop
    def run(self) -> None:
        self.started_at = time.monotonic()
        last_status = 0.0
        self.ready.set()
        try:
            while not self._stop.is_set():
                t_s = time.monotonic() - self.started_at
                if self.duration_s is not None and t_s >= self.duration_s:
                    break
                self._time_faults(t_s)
                now = wire_us()
                wait_us = (self.next_tick_us() - now) & 0xFFFFFFFF
                if wait_us > 1 << 31:
                    wait_us = 0
                if self._heap:  # the heap keeps unwrapped microseconds
                    wait_us = min(wait_us, max(0, self._heap[0][0] - self.unwrapped_now()))
                self.wait(min(wait_us, 50000) / 1e6)
                self._run_due()
                self.tick(wire_us())
                if self.status_line and time.monotonic() - last_status > 1.0:
                    last_status = time.monotonic()
                    sys.stderr.write("\r" + self.status_text() + "  ")
                    sys.stderr.flush()
        except BaseException as exc:  # reported by stop()/the CLI, never swallowed
            self.error = exc
        finally:
            if self.status_line:
                sys.stderr.write("\n")
            self.close_link()

    def _run_due(self) -> None:
        now = self.unwrapped_now()
        while self._heap and self._heap[0][0] <= now:
            _, _, fn, args = heapq.heappop(self._heap)
            fn(*args)

    @staticmethod
    def unwrapped_now() -> int:
        return time.monotonic_ns() // 1000

    def _time_faults(self, t_s: float) -> None:
        f = self.faults
        if f.temp_rise and not self._temp_done and t_s >= f.temp_rise[0]:
            self._temp_done = True
            self.heat(f.temp_rise[1])
        if f.disconnect_after_s is not None and not self.disconnected and t_s >= f.disconnect_after_s:
            self.disconnected = True
            self.disconnect()

    # -- thread control
    def start(self) -> "Runner":
        self._thread = threading.Thread(target=self.run, name=self.name, daemon=True)
        self._thread.start()
        if not self.ready.wait(5.0):
            raise RuntimeError("simulator thread did not start within 5 s")
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise RuntimeError(f"simulator thread did not stop within {timeout} s")
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.error is not None:
            raise RuntimeError(f"simulator failed: {self.error!r}") from self.error

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
