"""gaitcast run's LSL inlet through the session, against pylsl outlets of this process on the
loopback-only configuration and the simulator over a pty: a stream that pauses and resumes, an
outlet that closes and comes back with the same source_id, and one that cannot come back. The
policy is gaitcast-rt's (tests/rt/test_rt_lsl.py): hold, SAFE, then re-enabled as soon as fresh
samples arrive, judged by their LSL capture stamps."""
import io
import re
import threading
import time

import numpy as np

from lsl_helpers import emg_outlet
from session_fixtures import bundle_recording
from test_session import _check_bookkeeping, _run
from gaitcast.cli.cmd_run import print_summary
from gaitcast.online import lsl_env

pylsl = lsl_env.import_pylsl()     # conftest.py has pointed LSLAPICFG at the loopback-only file
FS = 500.0


def _outlet(name, source_id):
    return emg_outlet(pylsl, name, source_id, fs=FS)


class Feeder(threading.Thread):
    """Pushes x at an amplifier's pace (5-sample chunks on absolute deadlines, stamped by liblsl
    when pushed). pause=(AT_S, DUR_S): nothing is pushed for DUR_S from stream second AT_S, and
    the samples after it follow on a schedule shifted by DUR_S (an amplifier that stopped
    delivering, then went on). stop_after_s: stop pushing at that stream second."""

    def __init__(self, outlet, x, pause=None, stop_after_s=None, burst=None):
        super().__init__(daemon=True)
        self.outlet, self.x, self.pause, self.stop_after_s = outlet, x, pause, stop_after_s
        self.burst = burst      # (AT_S, DUR_S): chunks held back, then pushed at once, stamped
        self._held = []         # when they were due (an amplifier's buffer after a stall)
        self.t_pause = self.t_resume = None
        self._halt = False

    def stop(self):
        self._halt = True

    def run(self):
        t0 = time.monotonic()
        for k in range(0, self.x.shape[0], 5):
            if self._halt or (self.stop_after_s is not None and k / FS >= self.stop_after_s):
                break
            shift = 0.0
            if self.pause is not None and k / FS >= self.pause[0]:
                shift = self.pause[1]
                if self.t_pause is None:
                    self.t_pause = time.monotonic_ns() // 1000
            time.sleep(max(0.0, t0 + shift + (k + 5) / FS - time.monotonic()))
            if shift and self.t_resume is None:
                self.t_resume = time.monotonic_ns() // 1000
            if self.burst is not None and self.burst[0] <= k / FS < sum(self.burst):
                self._held.append((self.x[k:k + 5], pylsl.local_clock()))
                continue
            if self._held:                # one push, so that one pull of the inlet gets it all
                xs = np.concatenate([h[0] for h in self._held])
                stamps = [st - (len(h) - 1 - j) / FS for h, st in self._held for j in range(len(h))]
                self.outlet.push_chunk(np.ascontiguousarray(xs), stamps)
                self._held = []
            self.outlet.push_chunk(self.x[k:k + 5])


def _session(tmp_path, name, feeders, duration_s, after_start=None):
    """Open `lsl:name`, start the feeders, run the session for duration_s over the UART simulator;
    `after_start` runs on a thread once the session is running (to close/reopen outlets)."""
    from gaitcast.online.policy import FaultPolicy
    from gaitcast.online.sources.lsl import LslSource

    src = LslSource(name, resolve_timeout_s=10)
    for f in feeders:
        f.start()
    helper = threading.Thread(target=after_start, daemon=True) if after_start else None
    if helper:
        helper.start()
    try:
        out = _run(tmp_path, "uart", source=src, duration_s=duration_s,
                   fault_policy=FaultPolicy(telemetry_wait_s=2.0))
    finally:
        for f in feeders:
            f.stop()
            f.join(5)
        if helper:
            helper.join(30)
        src.close()
    return out


def _events(log):
    return log.meta["events"]


def _not_driving(dev):
    """The device ended IDLE (the session's DISABLE) or SAFE (its watchdog tripped first on a
    starved machine: DISABLE then changes nothing): never ACTIVE."""
    return dev.get("state", 0) in (0, 2)


def _first(log, kind, after=0):
    return next(e["t_us"] for e in _events(log) if e["kind"] == kind and e["t_us"] >= after)


def _check_gap_policy(log, rt):
    """hold (flag 8, the last target repeated), SAFE, nothing sent while no data comes, then
    re-enabled within a few periods of the stream's return and targets flowing again."""
    ev = _events(log)
    kinds = [e["kind"] for e in ev]
    for k in ("source_stall", "hold", "safe_state", "source_resumed"):
        assert k in kinds, (k, kinds)
    t_back = _first(log, "source_resumed")
    t_stall = max(e["t_us"] for e in ev if e["kind"] == "source_stall" and e["t_us"] < t_back)
    # SAFE after the hold limit; on a starved machine the device's watchdog may have put it
    # there first (a device_fault event), which the policy handles alike.
    t_safe = max(e["t_us"] for e in ev if e["kind"] == "safe_state" and e["t_us"] < t_back)
    c = log.columns
    act, w = c["action"], c["t_written_us"]
    held = act == "held"
    assert held.sum() >= 1 and np.all(c["flags"][held].astype(int) & 8)
    out = np.flatnonzero((act == "sent") | held)
    out = out[np.argsort(w[out], kind="stable")]               # in the order written
    for a, b in zip(out[:-1], out[1:]):
        if held[b]:
            assert c["angle_deg"][b] == c["angle_deg"][a]       # a hold never jumps
    # Nothing fresh is sent while the stream is silent, and nothing at all once SAFE.
    assert not ((w > t_stall) & (w < t_back) & (act == "sent")).any()
    assert not ((w > t_safe) & (w < t_back) & held).any()
    # Back: the fresh samples are on time by their capture stamps, so the joint is re-enabled at
    # the next clean prediction: within 10 periods (a sample count would call them stale for 10 s).
    t_en = _first(log, "enabled", t_back)
    print(f"re-enabled {(t_en - t_back) / 1000:.1f} ms after the stream's return")   # pytest -s
    assert t_en - t_back < 10 * rt.stride / rt.fs * 1e6, (t_en - t_back) / 1000
    assert ((w > t_back) & (act == "sent")).sum() >= 10


def test_a_paused_lsl_stream_is_re_enabled_within_a_few_periods(tmp_path):
    rec = bundle_recording(repeats=3)                            # 9 s at 500 Hz
    x = np.ascontiguousarray(rec.emg, dtype=np.float32)
    name = "gc-session-pause"
    feed = Feeder(_outlet(name, "gc-session-pause-id"), x, pause=(2.0, 1.0))
    s, log, dev, rt = _session(tmp_path, name, [feed], duration_s=5.5)
    _check_gap_policy(log, rt)
    _check_bookkeeping(log, rt, s)
    assert s["end_reason"] == "duration reached"
    assert s["telemetry_received"] == s["targets_sent"] + s["targets_held"]
    assert _not_driving(dev)
    # The source's own timing report: capture -> arrival per block, and the time correction.
    src = log.meta["summary"]["source"]
    assert src["kind"] == "lsl" and src["source_id"] == "gc-session-pause-id"
    assert src["capture_to_arrival_ms"]["blocks"] > 100
    assert 0 <= src["capture_to_arrival_ms"]["p50"] < 50
    assert abs(src["time_correction_ms"]["last"]) < 5            # the same machine's clock
    out = io.StringIO()
    print_summary(s, out)
    assert re.search(r"LSL \d+\.\d+: capture -> arrival p50 [0-9.]+ ms", out.getvalue()), out.getvalue()


def test_a_backlog_released_at_once_is_judged_by_each_samples_capture(tmp_path):
    """300 ms of samples held back and pushed together, stamped when they were captured: one
    pull of the inlet holds them all, yet every stride boundary in them older than a period when
    it arrives is stale, not sent in a burst (the source hands a pull on in 10 ms blocks)."""
    rec = bundle_recording(repeats=2)
    x = np.ascontiguousarray(rec.emg, dtype=np.float32)
    name = "gc-session-burst"
    feed = Feeder(_outlet(name, "gc-session-burst-id"), x, burst=(2.0, 0.3))
    s, log, dev, rt = _session(tmp_path, name, [feed], duration_s=4.0)
    c = log.columns
    t = c["t_stream_s"]
    period_s = rt.stride / rt.fs
    old = (t >= 2.0) & (t < 2.3 - period_s - 0.01)     # released more than a period after capture
    assert old.sum() >= 4
    assert not (c["action"][old] == "sent").any(), c["action"][old]
    assert (c["action"][old] == "stale").all()
    assert ((t > 2.4) & (c["action"] == "sent")).sum() >= 10          # on time again after it
    assert s["end_reason"] == "duration reached"
    assert _not_driving(dev)


def test_an_lsl_outlet_reopened_with_the_same_source_id_resumes(tmp_path):
    rec = bundle_recording(repeats=4)                            # 12 s
    x = np.ascontiguousarray(rec.emg, dtype=np.float32)
    name, sid = "gc-session-vanish", "gc-session-vanish-id"
    holder = {"outlet": _outlet(name, sid)}
    first = Feeder(holder["outlet"], x, stop_after_s=2.0)

    def reopen():
        first.join(30)
        first.outlet = None
        holder.pop("outlet")                  # the last reference: the outlet closes
        time.sleep(1.5)
        back = _outlet(name, sid)             # the same source_id: liblsl reconnects the inlet
        holder["again"] = again = Feeder(back, x[int(3.5 * FS):])
        again.start()

    try:
        # liblsl's reconnection took 0.8 to 2.8 s after the new outlet appeared here (it resolves the
        # source_id again in waves): 9 s leaves time after the return.
        s, log, dev, rt = _session(tmp_path, name, [first], duration_s=9.0, after_start=reopen)
    finally:
        if "again" in holder:
            holder["again"].stop()
            holder["again"].join(5)
    assert s["end_reason"] == "duration reached", s["end_reason"]
    _check_gap_policy(log, rt)
    _check_bookkeeping(log, rt, s)
    assert _not_driving(dev)


def test_an_lsl_stream_that_cannot_recover_ends_the_session_as_source_lost(tmp_path):
    """An outlet without a source_id cannot be found again: its loss ends the session."""
    rec = bundle_recording(repeats=3)
    x = np.ascontiguousarray(rec.emg, dtype=np.float32)
    name = "gc-session-lost"
    holder = {"outlet": _outlet(name, "")}
    feed = Feeder(holder["outlet"], x, stop_after_s=2.0)

    def close():
        feed.join(30)
        feed.outlet = None
        holder.pop("outlet")

    s, log, dev, rt = _session(tmp_path, name, [feed], duration_s=20.0, after_start=close)
    assert s["end_reason"] == "source lost", s["end_reason"]
    assert s["targets_sent"] >= 10
    assert _not_driving(dev)
    assert log.meta["summary"]["source"]["source_id"] == ""
