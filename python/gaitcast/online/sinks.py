"""Target sinks: where each prediction goes. A lock around a `gaitcast.link.Link` and the
normalisation of its replies; everything link-specific is a capability of the Link itself.

    uart:PORT[@BAUD]  can:slcan:PORT  can:socketcan:CHANNEL  can:virtual   (gaitcast.link)
    none              nothing leaves the host (NullLink); targets are logged

The session calls `send` from the runtime loop's thread, `poll` from its telemetry thread and
`enable`/`disable`/`get_status` from the main and telemetry threads, so every link call goes
through one lock.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

from gaitcast.clock import host_us, unwrap32
from gaitcast.link import open_link
from gaitcast.online.bus_summary import sink_bus_summary
from gaitcast.online.can_log import log_bus_traffic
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


def _host_time(t32: int, now: int) -> int:
    """The link stamps replies with the wire clock (mod 2^32); unwrap against now (or use now)."""
    return unwrap32(int(t32), now) if t32 else now


class TargetSink:
    """A link to the exoskeleton (or to nothing, for `none`)."""

    def __init__(self, spec: str, link=None, can_log=None, **link_options):
        self.spec = spec
        self._lock = threading.Lock()
        self.link = link if link is not None else open_link(spec, **link_options)
        self.is_can = self.link.kind == "can"
        if can_log is not None and self.is_can:
            try:
                log_bus_traffic(self.link, can_log)
            except OSError as exc:
                self.link.close()
                raise SinkError(f"cannot write the CAN log {can_log}: {exc}") from exc

    @property
    def has_device(self) -> bool:
        """False for `none`: nothing answers, so silence is not a fault there."""
        return self.link.has_device

    def enable(self):
        """CLEAR_FAULTS then ENABLE: the device starts from its measured angle, rate limited, and
        accepts any first sequence number (no target of an earlier run can be replayed). Returns
        the device's STATUS after ENABLE."""
        with self._lock:
            self.link.clear_faults()
            return self.link.enable()

    def angle_at_enable(self) -> float | None:
        """The joint's measured angle as the device reported it at the last ENABLE, where the
        protocol carries one (CAN: MIT mode's ENTER reply); None otherwise."""
        a = self.link.angle_at_enable
        return None if a is None else float(a)

    def disable(self) -> None:
        with self._lock:
            self.link.disable()

    def get_status(self, timeout_s: float | None = None):
        """STATUS from the device. `timeout_s` bounds how long the link lock is held: a routine
        probe must never make the loop's next target wait behind a lost reply."""
        with self._lock:
            return self.link.get_status(timeout_s)

    def send(self, angle_deg: float, velocity_dps: float, t_emg_us: int, flags: int) -> tuple[int, int]:
        """Send one target; returns (seq, host time the frame was written). `flags` (the runtime's)
        stay in the session log: protocol v1 reserves the frame's flags byte, so 0 goes out
        (docs/protocol.md §2; tests/rt/test_rt_doc_device.py)."""
        with self._lock:
            seq = self.link.send_target(angle_deg, velocity_dps, t_emg_us & 0xFFFFFFFF, 0)
            return int(seq), host_us()

    def poll(self) -> list[Reply]:
        with self._lock:
            got = self.link.poll()
        t = host_us()
        return [Reply(_kind(o), _host_time(getattr(o, "t_host_rx_us", 0), t), o) for o in got or []]

    def fileno(self) -> int | None:
        """A descriptor that becomes readable when the device answers, so the telemetry thread
        can sleep in select() (GIL released) instead of polling; None when there is none."""
        return self.link.fileno()

    def errors(self) -> dict[str, int]:
        """The link's error counters by kind (crc, frame, nack_<reason>, lost, timeout, io...)."""
        with self._lock:
            return dict(self.link.stats.errors)

    def stats(self) -> dict:
        """Flat numeric counters for the summary."""
        with self._lock:
            st = self.link.stats
            out = {"sent": st.sent, "received": st.received}
            out.update({f"error_{k}": v for k, v in st.errors.items()})
            lat = st.latency_percentiles_ms()
        out.update({f"latency_{k}_ms": v for k, v in lat.items() if v is not None})
        return out

    def bus_summary(self) -> dict | None:
        """CAN: the bus state, its event counts and transitions (gaitcast.online.bus_summary)."""
        if self.link is None or not self.is_can:
            return None
        with self._lock:
            return sink_bus_summary(self.link)

    def close(self) -> None:
        with self._lock:
            self.link.close()
