"""Target sinks: where each prediction goes. A thin, thread-safe adapter over `gaitcast.link`.

    uart:PORT[@BAUD]  can:slcan:PORT  can:socketcan:CHANNEL  can:virtual   (gaitcast.link)
    none              nothing leaves the host; targets are stamped as written and logged

The session calls `send` from the runtime loop's thread, `poll` from its telemetry thread and
`enable`/`disable`/`recover` from the main thread, so every link call goes through one lock.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

from gaitcast.online.clock import now_us
from gaitcast.online.errors import SinkError


@dataclass
class Reply:
    """What the device said, normalised across UART and CAN: kind is telemetry, status, nack or
    other; t_host_us is when the host read it."""

    kind: str
    t_host_us: int
    obj: object


def _kind(obj) -> str:
    name = type(obj).__name__.lower()
    if name in ("telemetry", "status", "nack", "pong", "config"):
        return name
    if hasattr(obj, "seq") and hasattr(obj, "angle_deg"):
        return "telemetry"
    return "other"


class TargetSink:
    """A link to the exoskeleton (or to nothing, for `none`)."""

    def __init__(self, spec: str, link=None, **link_options):
        self.spec = spec
        self._lock = threading.Lock()
        self._seq = 0
        if link is not None:
            self.link = link
        elif spec == "none":
            self.link = None
        else:
            try:
                from gaitcast.link import open_link
            except ImportError as exc:
                raise SinkError(f"sink {spec!r}: the link package is not available ({exc}); use --sink "
                                "none to run without a device") from exc
            self.link = open_link(spec, **link_options)
        self.is_can = spec.startswith("can:")

    @property
    def has_device(self) -> bool:
        return self.link is not None

    def enable(self) -> None:
        """CLEAR_FAULTS then ENABLE: the device starts from its measured angle, rate limited, and
        accepts any first sequence number (no target of an earlier run can be replayed)."""
        if self.link is None:
            return
        with self._lock:
            self.link.clear_faults()
            self.link.enable()

    def disable(self) -> None:
        if self.link is None:
            return
        with self._lock:
            self.link.disable()

    def get_status(self):
        if self.link is None:
            return None
        with self._lock:
            return self.link.get_status()

    def send(self, angle_deg: float, velocity_dps: float, t_emg_us: int, flags: int) -> tuple[int, int]:
        """Send one target; returns (seq, host time the frame was written)."""
        with self._lock:
            if self.link is None:
                self._seq = (self._seq + 1) & 0xFFFF
                return self._seq, now_us()
            seq = self.link.send_target(angle_deg, velocity_dps, t_emg_us & 0xFFFFFFFF, flags)
            return int(seq), now_us()

    def poll(self) -> list[Reply]:
        if self.link is None:
            return []
        with self._lock:
            got = self.link.poll()
        t = now_us()
        if got is None:
            return []
        if not isinstance(got, (list, tuple)):
            got = [got]
        return [Reply(_kind(o), t, o) for o in got]

    def stats(self) -> dict:
        if self.link is None:
            return {}
        with self._lock:
            s = self.link.stats() if callable(getattr(self.link, "stats", None)) else getattr(self.link, "stats", {})
        return dict(s if isinstance(s, dict) else getattr(s, "__dict__", {}))

    def close(self) -> None:
        if self.link is not None:
            with self._lock:
                self.link.close()
