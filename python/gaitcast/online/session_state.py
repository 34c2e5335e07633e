"""What the parts of an online session share: the host state machine, one lock, the counters, the
targets awaiting telemetry, and the few clocks the policy reads. The parts (prediction path,
telemetry matcher, device supervisor, hold policy) each hold a reference to one of these."""
from __future__ import annotations

import collections
import threading
from dataclasses import dataclass, field

from gaitcast.clock import host_us
from gaitcast.online.host_state import HostState, HostStateMachine
from gaitcast.online.policy import FaultPolicy
from gaitcast.online.session_log import SessionLogWriter


@dataclass(eq=False)
class SessionShared:
    sink: object
    runtime: object
    policy: FaultPolicy
    period_us: int
    log: SessionLogWriter
    lock: threading.RLock = field(default_factory=threading.RLock)      # state, pending, counters
    log_lock: threading.Lock = field(default_factory=threading.Lock)
    counters: collections.Counter = field(default_factory=collections.Counter)
    pending: dict = field(default_factory=dict)      # seq -> row awaiting its TELEMETRY
    rows: list = field(default_factory=list)         # finished rows
    last_angle: float | None = None      # last target sent (deg), for the velocity feed-forward
    last_sent_us: int = 0                # host time the last target was written
    last_reply_us: int = 0               # host time the device last answered
    t_first_send: int = 0
    want_enable: bool = False            # set by the loop thread; the main thread re-enables
    hold_since: int | None = None
    last_measured: float | None = None   # the joint angle in the last TELEMETRY
    status_wanted: bool = False          # the device refused something: ask it why (STATUS)

    def __post_init__(self):
        self.machine = HostStateMachine(on_change=self._logged, on_illegal=self._illegal)

    # ---- state
    @property
    def state(self) -> HostState:
        return self.machine.state

    def go(self, new: HostState, reason: str) -> bool:
        """The one way to change the host state (checked against host_state.TRANSITIONS, logged)."""
        return self.machine.go(new, reason)

    def _logged(self, old, new, reason) -> None:
        self.event("state", old=str(old), new=str(new), reason=reason)

    def _illegal(self, old, new, reason) -> None:
        self.event("illegal_transition", old=str(old), new=str(new), reason=reason)

    # ---- the log
    def event(self, kind: str, t_us: int | None = None, **detail) -> None:
        self.counters[f"event_{kind}"] += 1
        with self.log_lock:
            self.log.event(kind, t_us if t_us is not None else host_us(), state=str(self.state), **detail)

    def finish(self, row: dict) -> None:
        with self.log_lock:
            self.log.row(**{k: v for k, v in row.items() if not k.startswith("_")})
        self.rows.append(row)
