"""gaitcast-rt's LSL inlet (liblsl loaded at run time, loopback-only configuration) against an
LSL outlet of this process and the simulator over a pty: the replay's targets, the refusals, a
stream that vanishes mid-session, and no socket of gaitcast-rt's that announces the stream
off this machine."""
import json
import os
import threading
import time

import numpy as np
import pytest

from lsl_helpers import bound_sockets, emg_outlet
from rt_util import BUNDLE, lsl_library_path, recording_csv, run_rt, simulator, start_rt
from gaitcast.online import lsl_env
from gaitcast.online.session_log import load_session

pylsl = lsl_env.import_pylsl()      # this process's outlets: the same loopback-only configuration
FS = 500.0
MULTICAST_PORT = 16571              # liblsl's discovery port; the loopback configuration keeps it


def _samples(csv_path):
    x = np.genfromtxt(csv_path, delimiter=",", comments="#", skip_header=2, dtype=np.float64)
    return np.ascontiguousarray(x[:, 1:4].astype(np.float32))     # time, RF, VL, BF, knee


def _outlet(name, channels=("RF", "VL", "BF"), fs=FS, source_id=None):
    return emg_outlet(pylsl, name, f"gc-rt-{name}" if source_id is None else source_id, channels, fs)


class Feeder(threading.Thread):
    """Pushes x at an amplifier's pace (5-sample chunks on absolute deadlines) once `go` is set."""

    def __init__(self, outlet, x, go, stop_after_s=None):
        super().__init__(daemon=True)
        self.outlet, self.x, self.go, self.stop_after_s = outlet, x, go, stop_after_s
        self.pushed = 0

    def run(self):
        self.go.wait(60)
        t0 = time.monotonic()
        for k in range(0, self.x.shape[0], 5):
            if self.stop_after_s is not None and k / FS >= self.stop_after_s:
                break
            time.sleep(max(0.0, t0 + (k + 5) / FS - time.monotonic()))
            self.outlet.push_chunk(self.x[k:k + 5])
            self.pushed += min(5, self.x.shape[0] - k)


def _wait_started(p, go):
    """Set `go` when gaitcast-rt prints its start line (source open, session built), so that the
    stream begins at sample 0 of the session as the replay does."""
    def watch():
        for line in p.stdout:
            if line.startswith("gaitcast-rt: lsl:"):
                go.set()
    threading.Thread(target=watch, daemon=True).start()


def _sent(folder):
    c = load_session(folder).columns
    return {int(s): a for s, a, act in zip(c["sample_index"], c["angle_deg"], c["action"]) if act == "sent"}


@pytest.fixture(scope="module")
def lsl_env_rt(rt_env):
    path = lsl_library_path()
    if path is None:
        pytest.fail("pylsl's liblsl is missing: `pip install pylsl` (requirements-dev.txt) ships it")
    env = dict(rt_env)
    env["GAITCAST_LSL_LIBRARY"] = path
    return env


def test_lsl_stream_gives_the_replays_targets_on_loopback_only(tmp_path, rt_exe, lsl_env_rt):
    rec = recording_csv(tmp_path / "data")
    sim = simulator(tmp_path / "sim-replay", "uart")
    try:
        r = run_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                   "--log", tmp_path / "replay", "--quiet")
    finally:
        sim.stop()
    assert r.returncode == 0, r.stderr
    x = _samples(rec)
    outlet = _outlet("gc-rt-parity")
    go = threading.Event()
    feed = Feeder(outlet, x, go)
    feed.start()
    sim = simulator(tmp_path / "sim-lsl", "uart")
    # A stray LSLAPICFG in the environment is overridden, as lsl_env.configure does.
    stray = tmp_path / "lan.cfg"
    stray.write_text("[multicast]\nResolveScope = site\n")
    env = dict(lsl_env_rt, LSLAPICFG=str(stray))
    try:
        p = start_rt(rt_exe, env, "--bundle", BUNDLE, "--source", "lsl:gc-rt-parity?timeout=10", "--sink",
                     sim.sink_spec, "--log", tmp_path / "lsl", "--quiet")
        _wait_started(p, go)
        assert go.wait(30), p.stderr.read() if p.poll() is not None else "no start line"
        time.sleep(0.5)
        socks = bound_sockets(p.pid)
        feed.join(60)
        time.sleep(1.0)                    # the last blocks reach the inlet
        p.terminate()                      # an LSL stream has no end: SIGTERM ends the session
        err = p.stderr.read()
        p.wait(30)
    finally:
        dev = sim.stop()
        del outlet
    assert p.returncode == 0, err
    assert dev.get("state") == 0           # left disabled
    a, b = _sent(tmp_path / "replay"), _sent(tmp_path / "lsl")
    common = sorted(set(a) & set(b))
    assert len(common) >= 0.9 * len(a) and len(common) >= 20
    assert max(abs(a[s] - b[s]) for s in common) < 1e-5
    log = load_session(tmp_path / "lsl")
    assert log.meta["source"] == "lsl:gc-rt-parity" and log.meta["channels"] == ["RF", "VL", "BF"]
    src = log.meta["summary"]["source"]
    assert src["kind"] == "lsl" and src["library_version"].startswith("1.")
    assert src["source_id"] == "gc-rt-gc-rt-parity" and src["samples"] == feed.pushed
    # LSL time stamps mapped to this host: a capture -> arrival delay, small and not negative
    # beyond the clocks' resolution on one machine.
    d = src["capture_to_arrival_ms"]
    assert d["blocks"] > 50 and -1.0 < d["p50"] < 50.0
    # The loopback configuration in force: the Python package's bytes, written to the session.
    cfg = tmp_path / "lsl" / "lsl_api.cfg"
    assert cfg.read_bytes() == lsl_env.LOOPBACK_CFG.read_bytes()
    assert src["config"] == str(cfg.resolve())
    # liblsl itself says which configuration it loaded (its log on stderr).
    assert f"Configuration loaded from {cfg.resolve()}" in err, err
    # An inlet's sockets: the data connection on loopback, no IPv6 socket, no discovery socket
    # beyond 127.0.0.1. (liblsl's UDP time-sync socket binds the wildcard address whatever the
    # configuration says, as for pylsl: docs/online.md "LSL and the network".)
    assert socks and not [s for s in socks if s[0].endswith("6")], socks
    assert [s for s in socks if s[0] == "tcp"] and all(s[1] == "127.0.0.1" for s in socks if s[0] == "tcp"), socks
    assert all(s[1] == "127.0.0.1" for s in socks if s[0] == "udp" and s[2] == MULTICAST_PORT), socks

def test_a_stream_with_other_channels_or_rate_is_refused(tmp_path, rt_exe, lsl_env_rt):
    two = _outlet("gc-rt-two", channels=("RF", "VL"))
    fast = _outlet("gc-rt-fast", fs=1000.0)
    swapped = _outlet("gc-rt-swapped", channels=("VL", "RF", "BF"))
    try:
        r = run_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-two?timeout=10", "--log", tmp_path / "a")
        assert r.returncode == 3 and "2 channels" in r.stderr and "expects 3" in r.stderr, r.stderr
        r = run_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-fast?timeout=10", "--log", tmp_path / "b")
        assert r.returncode == 3 and "sampling rate" in r.stderr and "resample" in r.stderr, r.stderr
        r = run_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-swapped?timeout=10", "--log", tmp_path / "c")
        assert r.returncode == 3 and "names and order" in r.stderr, r.stderr
    finally:
        del two, fast, swapped
    r = run_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-nobody?timeout=0.5", "--log", tmp_path / "d")
    assert r.returncode == 3 and "no LSL stream of that name" in r.stderr, r.stderr


def test_missing_liblsl_is_refused_with_where_to_get_it(tmp_path, rt_exe, rt_env):
    env = {k: v for k, v in rt_env.items() if k != "GAITCAST_LSL_LIBRARY"}
    for how in (["--lsl-library", str(tmp_path / "nowhere" / "liblsl.so.2")], []):
        e = dict(env, GAITCAST_LSL_LIBRARY=str(tmp_path / "nowhere" / "liblsl.so.2")) if not how else env
        r = run_rt(rt_exe, e, "--bundle", BUNDLE, "--source", "lsl:emg", *how, "--log", tmp_path / "s")
        assert r.returncode == 3, r.stderr
        for text in ("cannot load liblsl", "--lsl-library", "GAITCAST_LSL_LIBRARY", "pip install pylsl",
                     "pylsl/lib/liblsl.so.2", "aarch64"):
            assert text in r.stderr, (text, r.stderr)
    r = run_rt(rt_exe, env, "--bundle", BUNDLE, "--source", "lsl:emg", "--lsl-config", tmp_path / "none.cfg",
               "--lsl-library", tmp_path / "x.so", "--log", tmp_path / "s")
    assert r.returncode == 3 and "none.cfg does not exist" in r.stderr, r.stderr


def test_a_vanished_stream_holds_goes_safe_and_resumes_when_it_returns(tmp_path, rt_exe, lsl_env_rt):
    rec = recording_csv(tmp_path / "data", repeats=4)
    x = _samples(rec)
    outlet = _outlet("gc-rt-vanish", source_id="gc-rt-vanish-id")
    go = threading.Event()
    feed = Feeder(outlet, x, go, stop_after_s=2.0)
    feed.start()
    sim = simulator(tmp_path / "sim", "uart")
    try:
        p = start_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-vanish?timeout=10", "--sink",
                     sim.sink_spec, "--log", tmp_path / "s", "--duration", "9", "--quiet")
        # 9 s: liblsl reconnects 0.8 to 2.8 s after the new outlet appears (it resolves the
        # source_id again in waves; tests/online/test_session_lsl.py), so 6 s could end first.
        _wait_started(p, go)
        assert go.wait(30)
        feed.join(30)
        del outlet, feed                   # the outlet closes: the stream is gone
        time.sleep(1.5)
        # An outlet with the same source_id comes back: liblsl reconnects the inlet.
        back = _outlet("gc-rt-vanish", source_id="gc-rt-vanish-id")
        go2 = threading.Event()
        again = Feeder(back, x[int(3.5 * FS):], go2)
        go2.set()
        again.start()
        err = p.stderr.read()
        p.wait(60)
        again.join(30)
        del back
    finally:
        dev = sim.stop()
    assert p.returncode == 0, err
    log = load_session(tmp_path / "s")
    kinds = [e["kind"] for e in log.meta["events"]]
    for k in ("source_stall", "hold", "safe_state", "source_resumed"):   # the raw stall's policy
        assert k in kinds, (k, kinds)
    assert kinds.index("source_stall") < kinds.index("safe_state") < kinds.index("source_resumed")
    c = log.columns
    held = c["action"] == "held"
    assert held.sum() >= 3 and (c["flags"][held] == 8).all()      # the last target repeated, then SAFE
    # Nothing is sent between going safe and the stream's return.
    t_safe = next(e["t_us"] for e in log.meta["events"] if e["kind"] == "safe_state")
    t_back = next(e["t_us"] for e in log.meta["events"] if e["kind"] == "source_resumed")
    w = c["t_written_us"]
    assert not ((w > t_safe) & (w < t_back) & (c["action"] == "sent")).any()
    # Back: the fresh samples are on time by their LSL capture stamps (a sample count would call
    # them as late as the gap was long, and stale for the anchor's 10 s), so the joint is re-enabled.
    assert "enabled" in kinds[kinds.index("source_resumed"):]
    assert ((w > t_back) & (c["action"] == "sent")).sum() >= 10
    assert log.meta["summary"]["end_reason"] == "duration reached"
    assert dev.get("state") == 0


def test_a_stream_that_cannot_recover_ends_the_session_as_source_lost(tmp_path, rt_exe, lsl_env_rt):
    """An outlet without a source_id cannot be found again: its loss ends the session, DISABLE,
    exit 0 (as gaitcast run: tests/online/test_session_lsl.py)."""
    rec = recording_csv(tmp_path / "data", repeats=2)
    x = _samples(rec)
    outlet = _outlet("gc-rt-lost", source_id="")
    go = threading.Event()
    feed = Feeder(outlet, x, go, stop_after_s=2.0)
    feed.start()
    sim = simulator(tmp_path / "sim", "uart")
    try:
        p = start_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-lost?timeout=10", "--sink",
                     sim.sink_spec, "--log", tmp_path / "s", "--duration", "20", "--quiet")
        _wait_started(p, go)
        assert go.wait(30)
        feed.join(30)
        del outlet, feed                   # the outlet closes and cannot come back
        err = p.stderr.read()
        p.wait(30)
    finally:
        dev = sim.stop()
    assert p.returncode == 0, err
    log = load_session(tmp_path / "s")
    assert log.meta["summary"]["end_reason"] == "source lost"
    assert log.meta["summary"]["source"]["source_id"] == ""
    assert (log.columns["action"] == "sent").sum() >= 10
    assert dev.get("state", 0) in (0, 2)   # IDLE (DISABLE), or SAFE if its watchdog tripped first


class BurstFeeder(Feeder):
    """As Feeder, but the chunks due in [at_s, at_s + dur_s) are held back and then pushed in one
    push_chunk, stamped when they were due (an amplifier's buffer released after a stall)."""

    def __init__(self, outlet, x, go, at_s, dur_s):
        super().__init__(outlet, x, go)
        self.at_s, self.dur_s = at_s, dur_s

    def run(self):
        self.go.wait(60)
        t0 = time.monotonic()
        held = []
        for k in range(0, self.x.shape[0], 5):
            time.sleep(max(0.0, t0 + (k + 5) / FS - time.monotonic()))
            if self.at_s <= k / FS < self.at_s + self.dur_s:
                held.append((self.x[k:k + 5], pylsl.local_clock()))
                continue
            if held:
                xs = np.concatenate([h[0] for h in held])
                stamps = [st - (len(h) - 1 - j) / FS for h, st in held for j in range(len(h))]
                self.outlet.push_chunk(np.ascontiguousarray(xs), stamps)
                held = []
            self.outlet.push_chunk(self.x[k:k + 5])


def test_a_backlog_released_at_once_is_judged_by_each_samples_capture(tmp_path, rt_exe, lsl_env_rt):
    """300 ms held back and pushed at once: one pull holds it, yet every stride boundary in it
    older than a period on arrival is stale, not sent in a burst (as gaitcast run's inlet:
    tests/online/test_session_lsl.py)."""
    rec = recording_csv(tmp_path / "data", repeats=2)
    x = _samples(rec)
    outlet = _outlet("gc-rt-burst")
    go = threading.Event()
    feed = BurstFeeder(outlet, x, go, 2.0, 0.3)
    feed.start()
    sim = simulator(tmp_path / "sim", "uart")
    try:
        p = start_rt(rt_exe, lsl_env_rt, "--bundle", BUNDLE, "--source", "lsl:gc-rt-burst?timeout=10", "--sink",
                     sim.sink_spec, "--log", tmp_path / "s", "--duration", "4", "--quiet")
        _wait_started(p, go)
        assert go.wait(30)
        err = p.stderr.read()
        p.wait(60)
        feed.join(30)
    finally:
        dev = sim.stop()
    assert p.returncode == 0, err
    c = load_session(tmp_path / "s").columns
    t = c["t_stream_s"]
    old = (t >= 2.0) & (t < 2.3 - 0.05 - 0.01)        # released more than a period after capture
    assert old.sum() >= 4
    assert (c["action"][old] == "stale").all(), c["action"][old]
    assert ((t > 2.4) & (c["action"] == "sent")).sum() >= 10
    assert dev.get("state", 0) in (0, 2)
