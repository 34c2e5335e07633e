"""The host's side of an online session as a state machine: one enum, one transition table, one
function through which every transition goes (docs/online.md, "Faults and the safety policy").

    WARMUP  the models are warm, the device not yet enabled
    RUN     targets go out every period
    HOLD    no fresh prediction in time: the last safe target is repeated (at most hold_max_s)
    SAFE    no targets; the device is disabled or reports it is not ACTIVE; re-enabled on the next
            clean prediction
    LOST    the device does not answer; STATUS is asked every reconnect_s

An illegal transition is refused and logged (event "illegal_transition"); with
GAITCAST_STRICT_TRANSITIONS=1 (the test suite sets it) it raises instead.
"""
from __future__ import annotations

import os
import threading
from enum import Enum
from typing import Callable


class HostState(str, Enum):
    WARMUP = "warmup"
    RUN = "run"
    HOLD = "hold"
    SAFE = "safe"
    LOST = "lost"

    def __str__(self) -> str:     # the log and the summary write the plain name
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


WARMUP, RUN, HOLD, SAFE, LOST = HostState

# From each state, the states it may go to. Nothing returns to WARMUP; HOLD follows RUN only.
TRANSITIONS: dict[HostState, frozenset[HostState]] = {
    WARMUP: frozenset({RUN, SAFE, LOST}),
    RUN: frozenset({HOLD, SAFE, LOST}),
    HOLD: frozenset({RUN, SAFE, LOST}),
    SAFE: frozenset({RUN, LOST}),
    LOST: frozenset({SAFE, RUN}),
}

STRICT_ENV = "GAITCAST_STRICT_TRANSITIONS"


class IllegalTransition(RuntimeError):
    pass


class HostStateMachine:
    """`go(new, reason)` is the only way to change `state`. `on_change(old, new, reason)` is called for
    every transition (the session logs it) and `on_illegal(old, new, reason)` for refused ones."""

    def __init__(self, on_change: Callable[[HostState, HostState, str], None] | None = None,
                 on_illegal: Callable[[HostState, HostState, str], None] | None = None,
                 strict: bool | None = None):
        self._state = WARMUP
        self._lock = threading.Lock()
        self._on_change = on_change
        self._on_illegal = on_illegal
        self.strict = os.environ.get(STRICT_ENV) == "1" if strict is None else strict
        self.transitions = 0

    @property
    def state(self) -> HostState:
        return self._state

    def go(self, new: HostState, reason: str) -> bool:
        """Move to `new`; True when the state changed. Staying in the same state is not a transition."""
        new = HostState(new)
        with self._lock:
            old = self._state
            if new == old:
                return False
            if new not in TRANSITIONS[old]:
                if self.strict:
                    raise IllegalTransition(f"host state {old} -> {new} is not in the transition table ({reason})")
                ok = False
            else:
                self._state = new
                self.transitions += 1
                ok = True
        if ok and self._on_change is not None:
            self._on_change(old, new, reason)
        elif not ok and self._on_illegal is not None:
            self._on_illegal(old, new, reason)
        return ok

    def is_(self, *states: HostState) -> bool:
        return self._state in states
