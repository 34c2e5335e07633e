"""The abstract exoskeleton link and its statistics (one module per interface implements it)."""
from __future__ import annotations

import abc
import math
import time
from collections import deque
from dataclasses import dataclass, field, replace

from gaitcast.errors import GaitcastError
from gaitcast.link.protocol import Config, Status, Telemetry


class LinkError(GaitcastError):
    """The link failed: the device did not answer, refused a command, or the port vanished."""


@dataclass
class LinkStats:
    """Counters of one link. `errors` by kind: crc, frame, garbage_bytes, nack_<reason>,
    unmatched (an answer to no outstanding target), lost (no answer within the window), io."""
    sent: int = 0
    received: int = 0
    errors: dict[str, int] = field(default_factory=dict)
    last_heard_monotonic: float | None = None
    latencies_us: deque = field(default_factory=lambda: deque(maxlen=100_000))

    def error(self, kind: str, n: int = 1) -> None:
        if n:
            self.errors[kind] = self.errors.get(kind, 0) + n

    def heard(self) -> None:
        self.last_heard_monotonic = time.monotonic()

    def silent_for_s(self) -> float:
        """Seconds since the device was last heard (inf if never)."""
        if self.last_heard_monotonic is None:
            return math.inf
        return time.monotonic() - self.last_heard_monotonic

    def is_silent(self, timeout_s: float = 0.15) -> bool:
        return self.silent_for_s() > timeout_s

    def latency_percentiles_ms(self, qs=(50, 99)) -> dict[str, float | None]:
        s = sorted(self.latencies_us)
        out: dict[str, float | None] = {}
        for q in qs:
            out[f"p{q}"] = s[max(0, math.ceil(q / 100 * len(s)) - 1)] / 1000 if s else None
        out["max"] = s[-1] / 1000 if s else None
        return out

    def as_dict(self) -> dict:
        return {"sent": self.sent, "received": self.received, "errors": dict(self.errors),
                "silent_for_s": self.silent_for_s(), "latency_ms": self.latency_percentiles_ms()}


class Link(abc.ABC):
    """A link to the exoskeleton's actuator.

    Blocking calls (enable, disable, clear_faults, get_status, get_config, set_config, ping) wait
    for the device's answer up to `timeout_s` and raise LinkError on NACK or silence. The loop's
    calls never wait: send_target writes one frame and returns its sequence number; poll returns
    the telemetry that has arrived.
    """
    timeout_s: float = 0.5
    # Capabilities (python-can puts fileno() on BusABC the same way): what the session may ask
    # of any link without knowing which one it is.
    kind: str = "none"            # "uart", "can" or "none"
    has_device: bool = True       # False for NullLink: nothing answers, so silence is no fault

    def __init__(self) -> None:
        self.stats = LinkStats()
        self._seq = 0
        self.last_send_us: int | None = None  # host time (us, mod 2^32) the last target was written

    def next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        return self._seq

    @abc.abstractmethod
    def enable(self) -> Status: ...
    @abc.abstractmethod
    def disable(self) -> Status: ...
    @abc.abstractmethod
    def clear_faults(self) -> Status: ...
    @abc.abstractmethod
    def get_status(self, timeout_s: float | None = None) -> Status:
        """STATUS from the device, waiting at most `timeout_s` (default: the link's timeout_s)."""
    @abc.abstractmethod
    def get_config(self) -> Config: ...
    @abc.abstractmethod
    def set_config(self, config: Config | None = None, **fields) -> Config: ...
    @abc.abstractmethod
    def ping(self) -> float:
        """Round-trip time in seconds."""
    @abc.abstractmethod
    def send_target(self, angle_deg: float, velocity_dps: float = 0.0, t_emg_us: int | None = None,
                    flags: int = 0) -> int: ...
    @abc.abstractmethod
    def poll(self) -> list[Telemetry]: ...
    @abc.abstractmethod
    def close(self) -> None: ...

    def fileno(self) -> int | None:
        """A descriptor that becomes readable when the device answers (for select()); None if the
        link has none."""
        return None

    @property
    def angle_at_enable(self) -> float | None:
        """The joint's angle as the device reported it at the last ENABLE, where the protocol
        carries one (CAN MIT mode's ENTER reply); None otherwise."""
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @staticmethod
    def _merge_config(current: Config, config: Config | None, fields: dict) -> Config:
        if config is not None and fields:
            raise TypeError("set_config takes a Config or keyword fields, not both")
        bad = set(fields) - {"watchdog_ms", "min_angle_deg", "max_angle_deg", "max_rate_dps"}
        if bad:
            raise TypeError(f"unknown config field(s) {sorted(bad)}: use watchdog_ms, "
                            "min_angle_deg, max_angle_deg, max_rate_dps")
        return config if config is not None else replace(current, **fields)
