"""`none`: a link to nothing, for dry runs. Targets are counted; no telemetry ever arrives."""
from __future__ import annotations

from gaitcast.link import protocol as P
from gaitcast.link.base import Link
from gaitcast.clock import wire_us


class NullLink(Link):
    kind = "none"
    has_device = False

    def __init__(self) -> None:
        super().__init__()
        self._config = P.Config()
        self._state = P.IDLE

    def _status(self) -> P.Status:
        return P.Status(self._state, 0, self.stats.sent, 0, 0, 0)

    def enable(self):
        self._state = P.ACTIVE
        return self._status()

    def disable(self):
        self._state = P.IDLE
        return self._status()

    def clear_faults(self):
        return self._status()

    def get_status(self, timeout_s=None):
        return self._status()

    def get_config(self):
        return self._config

    def set_config(self, config=None, **fields):
        self._config = self._merge_config(self._config, config, fields)
        return self._config

    def ping(self) -> float:
        return 0.0

    def send_target(self, angle_deg, velocity_dps=0.0, t_emg_us=None, flags=0) -> int:
        self.stats.sent += 1
        self.last_send_us = wire_us()
        return self.next_seq()

    def poll(self):
        return []

    def close(self) -> None:
        pass
