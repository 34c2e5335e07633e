"""CAN traffic of a session as a candump .log (python-can's CanutilsLogWriter).

The CAN link owns its python-can bus and reads it itself, so the session logs traffic by wrapping
the bus object: every frame sent and received passes through, stamped with the host's wall clock
as candump does.
"""
from __future__ import annotations

import copy
import threading
import time
from pathlib import Path


class _LoggingBus:
    def __init__(self, bus, writer):
        self._bus, self._writer = bus, writer
        self._lock = threading.Lock()

    def _log(self, msg, rx: bool):
        m = copy.copy(msg)
        m.timestamp = time.time()
        m.is_rx = rx
        with self._lock:
            self._writer.on_message_received(m)

    def send(self, msg, *args, **kwargs):
        r = self._bus.send(msg, *args, **kwargs)
        self._log(msg, rx=False)
        return r

    def recv(self, *args, **kwargs):
        msg = self._bus.recv(*args, **kwargs)
        if msg is not None:
            self._log(msg, rx=True)
        return msg

    def shutdown(self):
        try:
            self._bus.shutdown()
        finally:
            with self._lock:
                self._writer.stop()

    def __getattr__(self, name):
        return getattr(self._bus, name)


def log_bus_traffic(link, path) -> None:
    """Wrap `link.bus` so its traffic goes to `path` in candump .log format."""
    import can  # deferred: python-can (CAN links only)


    bus = getattr(link, "bus", None)
    if bus is None:
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    link.bus = _LoggingBus(bus, can.CanutilsLogWriter(str(path), channel="can0"))
