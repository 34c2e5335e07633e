"""The online session against the simulator over UART and CAN pseudo-terminals: every target is
sent, answered and timed, the stamps are consistent, and the safety limits hold."""
import math
import os

import numpy as np
import pytest

from session_fixtures import bundle_recording, need_runtime, BUNDLE
from gaitcast.online.session_log import load_session


def _run(tmp_path, link, recording=None, faults=(), speed=1.0, **kw):
    need_runtime()
    from gaitcast.online.session import OnlineSession
    from gaitcast.apps.simulator import SimOptions, SimulatorProcess
    from gaitcast.online.sinks import TargetSink
    from gaitcast.online.sources import ReplaySource
    from gaitcast.runtime import Runtime

    rt = Runtime(BUNDLE)
    rec = recording or bundle_recording()
    sim = SimulatorProcess(tmp_path / "sim", SimOptions(link=link, faults=list(faults)))
    sink = TargetSink(sim.sink_spec, can_log=None)
    src = kw.pop("source", None) or ReplaySource(rec, speed=speed)
    try:
        s = OnlineSession(rt, src, sink, tmp_path / "log", device_log=sim.target_log, **kw).run()
    finally:
        sink.close()
        dev = sim.stop()
    return s, load_session(tmp_path / "log"), dev, rt


def _check_bookkeeping(log, rt, s):
    c = log.columns
    sent = c["action"] == "sent"
    assert sent.sum() == s["targets_sent"] > 0
    # Stamps are in order along the path of each target.
    a, h, r, w, rx = (c[f"t_{k}_us"][sent] for k in ("arrival", "handover", "ready", "written", "rx"))
    assert np.all(a <= h) and np.all(h <= r) and np.all(r <= w)
    ok = np.isfinite(rx)
    assert ok.mean() > 0.95
    assert np.all(rx[ok] >= w[ok]) and np.all(rx[ok] - w[ok] < 1e6)
    ap = c["t_apply_us"][sent]
    okp = np.isfinite(ap)
    assert okp.mean() > 0.9 and np.all(ap[okp] >= rx[okp])
    # The summary is the bookkeeping of these very stamps.
    total = (np.where(okp, ap, rx) - a) / 1000
    assert s["e2e_p50_ms"] == pytest.approx(np.percentile(total[np.isfinite(total)], 50, method="inverted_cdf"))
    assert s["lead_time_ms"] == pytest.approx(s["horizon_ms"] - s["e2e_p50_ms"])
    # One target per stride boundary, each from a window ending on a boundary.
    idx = c["sample_index"][sent].astype(int)
    assert np.all((idx - (rt.window_length - 1)) % rt.stride == 0)
    # Safety: joint limits and rate limit of the bundle hold for every target sent.
    lim = rt.manifest["safety"]
    ang = c["angle_deg"][sent]
    assert ang.min() >= lim["min_angle_deg"] - 1e-3 and ang.max() <= lim["max_angle_deg"] + 1e-3
    # The rate limit holds between consecutive predictions (a stale one in between is not sent).
    # A re-enable re-seeds the runtime from the joint's measured angle: the pair around it is
    # limited from that angle instead (test_first_target_is_rate_limited_from_the_device_angle).
    pred = np.isfinite(c["sample_index"])
    order = np.argsort(c["sample_index"][pred])
    si, pa = c["sample_index"][pred][order], c["angle_deg"][pred][order]
    consecutive = np.diff(si) == rt.stride
    tr = c["t_ready_us"][pred][order]
    period_us = rt.stride / rt.fs * 1e6
    for t_en in [e["t_us"] for e in log.meta["events"] if e["kind"] == "enabled"][1:]:
        consecutive &= ~((tr[:-1] - period_us < t_en) & (t_en < tr[1:] + period_us))
    step = lim["max_rate_deg_s"] * rt.stride / rt.fs
    assert np.all(np.abs(np.diff(pa))[consecutive] <= step + 1e-3)


@pytest.mark.parametrize("link", ["uart", "can"])
def test_session_over_the_simulator(tmp_path, link):
    from gaitcast.online.policy import FaultPolicy
    # Every target must get its reply; on a loaded machine one can take longer than the default
    # 0.5 s reply window, which would count it missing without any fault in the session.
    s, log, dev, rt = _run(tmp_path, link, fault_policy=FaultPolicy(telemetry_wait_s=2.0))
    assert s["telemetry_received"] == s["targets_sent"] + s["targets_held"]
    assert s["e2e_ends_at"] == "apply"
    assert s["counters"].get("event_enabled") == 1
    if os.path.exists("/proc/stat"):        # steal accounting is reported beside the misses
        assert s["counters"]["host_steal_ms"] >= 0
    _check_bookkeeping(log, rt, s)
    # The exoskeleton followed: its measured angle is finite and within its joint range.
    m = log.columns["measured_deg"][np.isfinite(log.columns["measured_deg"])]
    assert m.size and m.min() >= -1 and m.max() <= 121
    # The device ended disabled: the session sent DISABLE on the way out.
    assert dev.get("state", 0) == 0


def _events(log):
    return [e["kind"] for e in log.meta["events"]]


def test_faults_are_detected_handled_and_logged(tmp_path):
    """The demo's loop with fault injection on both sides: a source stall longer than the hold
    limit, a NaN burst, byte corruption on the wire and a device silence long enough to trip
    its watchdog. Each is detected, logged, handled by the policy, and the session recovers."""
    from gaitcast.online.sources import ReplayFaults, ReplaySource

    rec = bundle_recording(repeats=3)           # 9 s
    src = ReplaySource(rec, faults=ReplayFaults(stall_at_s=1.5, stall_s=0.9, nan_at_s=4.0, nan_s=0.2))
    s, log, dev, rt = _run(tmp_path, "uart", source=src,
                           faults=["--corrupt-rate", "0.002", "--silence", "6.0:0.5", "--seed", "3"])
    ev = _events(log)
    c = log.columns
    act = c["action"]
    # Stall: hold the last safe target (flag HELD), then the safe state, then recover.
    assert "source_stall" in ev and "hold" in ev and "source_resumed" in ev
    held = act == "held"
    assert held.sum() >= 3 and np.all(c["flags"][held].astype(int) & 8)
    # Each hold repeats the target sent just before it (rows are in send order): no jump.
    out = np.flatnonzero((act == "sent") | held)
    for a, b in zip(out[:-1], out[1:]):
        if held[b]:
            assert c["angle_deg"][b] == c["angle_deg"][a]
    reasons = [e.get("reason", "") for e in log.meta["events"] if e["kind"] == "safe_state"]
    assert any("source stalled" in r for r in reasons)
    assert "nack" not in " ".join(str(e) for e in log.meta["events"] if e["t_us"] < log.meta["events"][ev.index("safe_state")]["t_us"])
    # The backlog released when the stall ends is old data: none of it is sent. Every target sent
    # is at most about a period older than its data's due time (the replay's own schedule).
    assert s["stale"] > 5
    due = np.nanmin(c["t_arrival_us"] - c["t_stream_s"] * 1e6) + c["t_stream_s"] * 1e6
    sent_rows = act == "sent"
    assert np.all(c["t_written_us"][sent_rows] - due[sent_rows] < 70_000)
    assert s["counters"]["predictions_nonfinite_input"] > 0
    assert np.any(c["flags"].astype(int) & 16)
    # Device silence: detected, the device came back (in SAFE: its watchdog tripped), re-enabled.
    assert "device_silent" in ev and "device_back" in ev
    faults = " ".join(e.get("faults", "") for e in log.meta["events"] if e["kind"] == "device_fault")
    assert "watchdog" in faults
    assert s["counters"]["event_enabled"] >= 3          # start, after the stall, after the silence
    # Corruption: the device counted receive errors and the session reported them.
    assert "device_rx_errors" in ev or "link_errors" in ev
    # After every recovery targets flow again, and the session ends sending, then DISABLEs.
    assert act[-1] == "sent" or act[-5:].tolist().count("sent") >= 3
    assert dev.get("state", 0) == 0
    # Safety held throughout: no target left the joint limits or the rate limit between sends.
    lim = rt.manifest["safety"]
    sent = c["angle_deg"][(act == "sent") | (act == "held")]
    assert sent.min() >= lim["min_angle_deg"] - 1e-3 and sent.max() <= lim["max_angle_deg"] + 1e-3


def test_wrong_channel_count_is_refused_before_anything_is_sent(tmp_path):
    need_runtime()
    from gaitcast.errors import GaitcastError
    from gaitcast.online.session import OnlineSession
    from gaitcast.online.sinks import TargetSink
    from gaitcast.online.sources import ReplaySource
    from gaitcast.runtime import Runtime

    rec = bundle_recording(channels=("RF", "VL"))
    sink = TargetSink("none")
    with pytest.raises(GaitcastError, match="2 channels .* expects 3"):
        OnlineSession(Runtime(BUNDLE), ReplaySource(rec), sink, tmp_path / "log")
    assert sink.link.stats.sent == 0


def test_lsl_source_through_the_session(tmp_path):
    """lsl-replay's outlet on loopback -> LSL inlet -> runtime loop -> UART simulator."""
    import threading

    from gaitcast.online.lsl_outlet import LslReplay
    from gaitcast.online.sources.lsl import LslSource

    rec = bundle_recording()
    pub = LslReplay(rec, "gc-session-test", speed=1.0)
    th = threading.Thread(target=lambda: (pub.wait_for_consumers(10), pub.run()), daemon=True)
    src = LslSource("gc-session-test", resolve_timeout_s=10)
    th.start()
    try:
        s, log, dev, rt = _run(tmp_path, "uart", source=src, duration_s=2.5)
    finally:
        pub.stop()
        th.join(5)
        src.close()
    assert s["targets_sent"] >= 30
    assert s["telemetry_received"] == s["targets_sent"] + s["targets_held"]
    _check_bookkeeping(log, rt, s)


def test_faster_replay_runs_the_loop_faster_and_keeps_stream_time(tmp_path):
    """speed=4: one cycle per stride still (period 12.5 ms of host time), and the logged true
    angle is the recording's at window end + the 50 ms horizon of stream time."""
    need_runtime()
    from gaitcast.online.session import OnlineSession
    from gaitcast.online.sinks import TargetSink
    from gaitcast.online.sources import ReplaySource
    from gaitcast.runtime import Runtime

    rec = bundle_recording(repeats=2)
    rt = Runtime(BUNDLE)
    s = OnlineSession(rt, ReplaySource(rec, speed=4.0), TargetSink("none"), tmp_path / "log").run()
    log = load_session(tmp_path / "log")
    assert log.meta["speed"] == 4.0 and log.period_ms == pytest.approx(12.5)
    assert s["loop"]["cycles"] >= 0.9 * (rec.duration_s / 0.05 - 4)
    c = log.columns
    t = c["t_stream_s"] + 0.05
    want = np.interp(t, np.arange(rec.angle.size) / rec.angle_fs, rec.angle)
    ok = np.isfinite(c["true_deg"])
    assert ok.sum() > 50
    np.testing.assert_allclose(c["true_deg"][ok], want[ok], atol=1e-6)


def test_device_fault_is_not_re_enabled_before_its_cooldown(tmp_path):
    """An overheating joint (the simulator's --temp-rise) faults: the session learns why from
    STATUS, stops sending, and does not hammer CLEAR_FAULTS + ENABLE while it is hot."""
    rec = bundle_recording(repeats=2)    # 6 s
    s, log, dev, rt = _run(tmp_path, "uart", recording=rec, faults=["--temp-rise", "1.5:100"])
    ev = log.meta["events"]
    faults = " ".join(e.get("faults", "") for e in ev if e["kind"] in ("device_fault", "enable_refused"))
    assert "over_temperature" in faults
    assert any(e["kind"] == "safe_state" for e in ev)
    t_fault = min(e["t_us"] for e in ev if e["kind"] == "safe_state")
    # No re-enable within the cooldown (5 s) of the fault, so at most the start's ENABLE here.
    assert [e for e in ev if e["kind"] == "enabled" and e["t_us"] > t_fault] == []
    c = log.columns
    after = c["t_ready_us"] > t_fault + 100_000
    assert after.any() and not np.any(c["action"][after] == "sent")


@pytest.mark.parametrize("link", ["uart", "can"])
def test_first_target_is_rate_limited_from_the_device_angle(tmp_path, link):
    # The joint starts far from where the model puts it: the first target after ENABLE must start
    # from the joint's measured angle, never jump (seeded from the ENABLE reply on CAN, from a probe
    # target's TELEMETRY on UART).
    start = 0.0   # the fixture model's first angles are about 60 deg, two rate steps away
    s, log, dev, rt = _run(tmp_path, link, faults=["--start-angle", str(start)])
    c = log.columns
    sent = c["action"] == "sent"
    order = np.argsort(c["t_written_us"][sent])
    ang = c["angle_deg"][sent][order]
    lim = rt.manifest["safety"]
    step = lim["max_rate_deg_s"] * rt.stride / rt.fs
    assert s["counters"].get("safety_seeded") == 1
    ev = [e for e in log.meta["events"] if e["kind"] == "enabled"]
    assert ev and abs(ev[0]["seed_deg"] - start) < 1.0
    from gaitcast.runtime import FLAGS

    assert abs(ang[0] - start) <= step + 1.0
    # The model wanted more than a step away: the first target was rate limited from the joint.
    assert int(c["flags"][sent][order][0]) & FLAGS["RATE_LIMITED"]
    assert np.all(np.abs(np.diff(ang)) <= step + 1e-3)
