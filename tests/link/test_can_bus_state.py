"""CAN bus state and recovery (docs/protocol.md, "Bus state and recovery"): error-passive, bus-off
for a while, a bus that never comes back, an adapter that vanishes; slcan over a pty and
python-can's virtual bus. The faults are switched on and off by the test (no timing is relied on:
every wait is for a condition)."""
import math
import time

import pytest

from gaitcast_sim import Simulator
from gaitcast.link import LinkError, open_link
from gaitcast.link import protocol as P
from linktest_util import wait_for

FOREVER = [(0.0, math.inf)]


def drive(link, n, angle=15.0):
    got = []
    for _ in range(n):
        link.send_target(angle)
        got += link.poll()
        time.sleep(0.003)
    wait_for(lambda: got.extend(link.poll()) or len(got) >= n, 2.0)
    return got


def status_until(link, ok, tries=40):
    """get_status until ok(result or exception); returns the last result or exception."""
    last = None
    for _ in range(tries):
        try:
            last = link.get_status()
        except LinkError as exc:
            last = exc
        if ok(last):
            return last
        time.sleep(0.01)
    return last


@pytest.fixture
def slcan(tmp_path):
    path = str(tmp_path / "slcan")
    sim = Simulator("can", interface="slcan", pty_link=path).start()
    link = open_link(f"can:slcan:{path}", timeout_s=0.2)
    link.reopen_every_s = 0.0
    yield sim, link
    link.close()
    sim.stop()


def test_slcan_error_passive_is_seen_counted_and_frames_still_flow(slcan):
    sim, link = slcan
    link.enable()
    assert link.bus_state() == "active"
    sim.faults.error_bursts = FOREVER
    assert wait_for(lambda: link.bus_state() == "passive", 5.0)
    assert link.stats.errors["bus_error_passive"] == 1
    assert len(drive(link, 10)) == 10            # error-passive still delivers frames
    sim.faults.error_bursts = []
    assert wait_for(lambda: link.bus_state() == "active", 5.0)
    assert link.health.as_dict()["transitions"][-1]["state"] == "active"


def test_slcan_bus_off_goes_safe_reopens_and_reenables_after_reading_state(slcan):
    sim, link = slcan
    link.enable()
    assert len(drive(link, 5)) == 5
    sim.faults.bus_off = FOREVER
    link.send_target(15.0)                         # refused by the adapter: bus-off latches
    assert wait_for(lambda: sim._adapter.bus_off, 2.0)
    # Still bus-off: the probes re-open (C, O) and find the bus off again; nothing is enabled.
    for _ in range(3):
        with pytest.raises(LinkError):
            link.get_status()
    assert wait_for(lambda: pytest.raises(LinkError, link.get_status)
                    and link.stats.errors.get("bus_reopened", 0) >= 2, 10.0)
    assert link.stats.errors["bus_off"] >= 1
    assert link._state == P.SAFE                   # host-side safe state
    assert link.send_target(15.0) and link.stats.errors.get(f"nack_{P.NACK_NOT_ENABLED}")
    # The physical fault ends: the adapter stays bus-off until the host re-opens it, then the
    # motor's state is read back (a ping) before the session may CLEAR_FAULTS + ENABLE.
    sim.faults.bus_off = []
    assert sim._adapter.bus_off
    st = status_until(link, lambda r: isinstance(r, P.Status))
    assert isinstance(st, P.Status) and st.state == P.SAFE
    assert not sim._adapter.bus_off
    link.clear_faults()
    assert link.enable().state == P.ACTIVE
    assert len(drive(link, 5)) == 5
    assert sim.summary()["bus_off_entries"] >= 1


def test_slcan_adapter_gone_never_comes_back(slcan):
    sim, link = slcan
    link.enable()
    drive(link, 3)
    sim.disconnect()                               # the USB adapter is unplugged
    for _ in range(3):
        with pytest.raises(LinkError, match="gone|failed|cannot open"):
            link.get_status()
    assert link.health.state == "gone"
    assert link.stats.errors["bus_adapter_gone"] == 1
    assert link.stats.errors["bus_reopen_failed"] >= 2   # probes 2 and 3 (the first found it gone)
    assert link._state == P.SAFE


def test_virtual_bus_error_frames_bus_off_and_restart():
    with Simulator("can", interface="virtual", channel="busstate") as sim:
        with open_link("can:virtual:busstate", timeout_s=0.2) as link:
            link.reopen_every_s = 0.0
            link.enable()
            drive(link, 3)
            sim.faults.error_bursts = FOREVER
            assert wait_for(lambda: link.poll() is not None and link.health.state == "passive", 2.0)
            sim.faults.error_bursts = []
            sim.faults.bus_off = FOREVER
            assert wait_for(lambda: link.poll() is not None and link.health.state == "bus_off", 2.0)
            with pytest.raises(LinkError):     # re-opened, but the motor does not answer
                link.get_status()
            assert link._state == P.SAFE
            sim.faults.bus_off = []            # the kernel's restart-ms restarts the controller
            st = status_until(link, lambda r: isinstance(r, P.Status))
            assert isinstance(st, P.Status)
            assert link.stats.errors["bus_error_frames"] >= 2
            link.clear_faults()
            assert link.enable().state == P.ACTIVE
