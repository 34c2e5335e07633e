"""The host state machine: one table, one transition function, every change logged with a reason."""
import pytest

from gaitcast.online.host_state import (HOLD, LOST, RUN, SAFE, TRANSITIONS, WARMUP, HostState,
                                        HostStateMachine, IllegalTransition)


def test_table_covers_every_state_and_never_returns_to_warmup():
    assert set(TRANSITIONS) == set(HostState)
    assert all(WARMUP not in to for to in TRANSITIONS.values())
    assert {s for s, to in TRANSITIONS.items() if HOLD in to} == {RUN}


def test_every_allowed_transition_goes_through_and_is_reported():
    for old, targets in TRANSITIONS.items():
        for new in targets:
            seen = []
            m = HostStateMachine(on_change=lambda a, b, r: seen.append((a, b, r)), strict=True)
            m._state = old
            assert m.go(new, "because") and m.state == new
            assert seen == [(old, new, "because")]


def test_staying_is_not_a_transition():
    m = HostStateMachine(strict=True)
    assert not m.go(WARMUP, "again") and m.transitions == 0


@pytest.mark.parametrize("old, new", [(SAFE, HOLD), (LOST, HOLD), (RUN, WARMUP), (WARMUP, HOLD)])
def test_an_illegal_transition_raises_when_strict_and_is_refused_and_logged_otherwise(old, new):
    m = HostStateMachine(strict=True)
    m._state = old
    with pytest.raises(IllegalTransition, match=f"{old} -> {new}"):
        m.go(new, "test")
    refused = []
    m = HostStateMachine(on_illegal=lambda a, b, r: refused.append((a, b)), strict=False)
    m._state = old
    assert not m.go(new, "test") and m.state == old and refused == [(old, new)]


def test_states_read_as_their_names():
    assert RUN == "run" and f"{LOST:6s}" == "lost  " and str(SAFE) == "safe"


def test_the_suite_runs_strict():
    assert HostStateMachine().strict
