"""A session over slcan survives a bus-off: it goes safe, re-opens the adapter, reads the motor's
state back, re-enables, and reports the bus state and the recovery in its summary, log and printed
summary (docs/protocol.md "Bus state and recovery"). The fault is switched by a watcher on
conditions (targets sent, bus-off seen), not at fixed times."""
import io
import math
import threading
import time

from session_fixtures import BUNDLE, bundle_recording, need_runtime


def test_session_recovers_from_a_bus_off_and_summarises_it(tmp_path):
    need_runtime()
    from gaitcast_sim import Simulator
    from gaitcast.cli.cmd_run import print_summary
    from gaitcast.online.session import OnlineSession
    from gaitcast.online.session_log import load_session
    from gaitcast.online.sinks import TargetSink
    from gaitcast.online.sources import ReplaySource
    from gaitcast.runtime import Runtime

    path = str(tmp_path / "slcan")
    with Simulator("can", interface="slcan", pty_link=path, start_angle_deg=20.0) as sim:
        sink = TargetSink(f"can:slcan:{path}")
        session = OnlineSession(Runtime(BUNDLE), ReplaySource(bundle_recording(repeats=10), speed=1.0),
                                sink, tmp_path / "log", pin_cpus=False)
        steps = []

        def watcher():
            deadline = time.monotonic() + 60
            def until(cond):
                while not cond() and time.monotonic() < deadline:
                    time.sleep(0.01)
                return cond()
            if until(lambda: sim.actuator.commands > 30):
                sim.faults.bus_off = [(0.0, math.inf)]          # a loose connector
                steps.append("bus off")
            if until(lambda: sim._adapter.bus_off and session.state in ("lost", "safe")):
                time.sleep(0.3)                                 # it stays off for a while
                sim.faults.bus_off = []
                steps.append("bus back")
            n = session.counters["enables"]
            if until(lambda: session.counters["enables"] > n or session.counters["enables"] >= 2):
                c = sim.actuator.commands
                until(lambda: sim.actuator.commands > c + 10)   # it runs again
                steps.append("running again")
            session.request_stop()

        t = threading.Thread(target=watcher, daemon=True)
        t.start()
        try:
            s = session.run()
        finally:
            sink.close()
        t.join(5)
    assert steps == ["bus off", "bus back", "running again"], steps
    bus = s["bus"]
    assert bus["counts"]["bus_off"] >= 1 and bus["counts"]["bus_reopened"] >= 1
    assert bus["reenables"] >= 1 and bus["state"] == "active"
    assert s["counters"]["link_error_bus_off"] >= 1
    out = io.StringIO()
    print_summary(s, out)
    line = [x for x in out.getvalue().splitlines() if x.strip().startswith("CAN bus:")]
    assert line and "bus-off " in line[0] and "re-opened " in line[0], out.getvalue()
    log = load_session(tmp_path / "log")
    events = log.meta["events"]
    assert any(e["kind"] == "link_errors" and e.get("error") == "bus_off" for e in events)
    assert any(e["kind"] == "link_errors" and e.get("error") == "bus_reopened" for e in events)
    assert sum(e["kind"] == "enabled" for e in events) >= 2
    assert log.meta["summary"]["bus"]["counts"]["bus_off"] >= 1
