"""gaitcast-rt over UART (protocol v1) against the simulator on a pty: latency bookkeeping, safety
limits, the watchdog, signals, fault injection, refusals, and parity with `gaitcast run`."""
import json
import os
import shutil
import signal
import time

import numpy as np
import pytest

from rt_util import BUNDLE, recording_csv, run_python, run_rt, simulator, start_rt
from gaitcast.online.session_log import COLUMNS, load_session


def _sim(tmp_path, name, link="uart", faults=()):
    return simulator(tmp_path / name, link, faults)


def _limits():
    m = json.loads((BUNDLE / "manifest.json").read_text())["safety"]
    return float(m["min_angle_deg"]), float(m["max_angle_deg"]), float(m["max_rate_deg_s"])


def check_bookkeeping_and_limits(log, period_s=0.05):
    c = log.columns
    sent = c["action"] == "sent"
    assert sent.sum() >= 20
    st = {k: c[f"t_{k}_us"][sent] for k in ("arrival", "handover", "ready", "written", "reply")}
    # Every stamp present on a sent row, and in the order the target passed them.
    for k in ("arrival", "handover", "ready", "written"):
        assert np.isfinite(st[k]).all(), k
    assert (st["arrival"] <= st["handover"]).all() and (st["handover"] <= st["ready"]).all()
    assert (st["ready"] <= st["written"]).all()
    answered = np.isfinite(st["reply"])
    assert answered.mean() > 0.9 and (st["reply"][answered] >= st["written"][answered]).all()
    assert (st["written"] - st["arrival"] < period_s * 1e6).all()      # none late
    assert np.isfinite(c["compute_us"][sent]).all() and (c["compute_us"][sent] > 0).all()
    lo, hi, rate = _limits()
    a = c["angle_deg"][sent]
    assert (a >= lo - 1e-6).all() and (a <= hi + 1e-6).all()
    assert (np.abs(np.diff(a)) <= rate * period_s + 1e-3).all()


def check_steal(folder, log, stdout):
    """Hypervisor steal as gaitcast run records it: steal.txt in its sampler's format, the
    session's steal in the counters and printed, and each missed deadline attributed as
    gaitcast.online.steal_attribution.attribute does from the same samples."""
    from gaitcast.online.steal_attribution import StealSampler, attribute, session_steal

    sm, counters = log.meta["summary"], log.meta["counters"]
    att = sm["steal_attribution"]
    loop_known = "loop_cpu_steal_ms" in counters
    samples = StealSampler(folder / "steal.txt", cpu=att["sampler"]["loop_cpu"] if loop_known else None).samples()
    assert len(samples["t_us"]) == att["sampler"]["samples"] >= 30       # every 20 ms over >= 2 s
    assert (np.diff(samples["t_us"]) > 0).all()
    assert session_steal(samples) == {k: counters[k] for k in ("host_steal_ms", "loop_cpu_steal_ms") if k in counters}
    assert f"hypervisor steal during the session: {counters['host_steal_ms']:.1f} ms" in stdout
    for k in ("missed_deadlines_during_steal", "missed_deadlines_during_host_steal", "missed_deadlines_during_stall",
              "missed_deadlines_unexplained", "missed_deadlines_steal_unknown"):
        assert isinstance(sm[k], int), k
    keys = ("kind", "sample_index", "t0_us", "t1_us", "data_late_ms", "compute_ms")
    nan = float("nan")
    misses = [{k: (nan if k in ("t0_us", "t1_us") and m[k] is None else m[k]) for k in keys} for m in att["misses"]]
    for py, rt in zip(attribute(misses, samples, period_us=att["sampler"]["period_ms"] * 1000), att["misses"]):
        assert all(py[k] == rt[k] for k in ("host_steal_ms", "loop_cpu_steal_ms", "steal", "sampler_gap_ms", "stall")), (py, rt)


def test_uart_end_to_end_and_parity_with_gaitcast_run(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data")
    sim = _sim(tmp_path, "sim-rt")
    try:
        r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                   "--device-log", sim.target_log, "--log", tmp_path / "rt", "--quiet")
    finally:
        dev = sim.stop()
    assert r.returncode == 0, r.stderr
    assert "session:" in r.stdout and "end-to-end latency" in r.stdout
    log = load_session(tmp_path / "rt")       # the same format: header and session.json checked
    assert tuple((tmp_path / "rt" / "session.csv").read_text().splitlines()[0].split(",")) == COLUMNS
    check_bookkeeping_and_limits(log)
    c = log.columns
    sent = c["action"] == "sent"
    # The device's own stamps: received after written, applied after received.
    rx, ap, w = c["t_rx_us"][sent], c["t_apply_us"][sent], c["t_written_us"][sent]
    assert np.isfinite(rx).mean() > 0.9 and np.isfinite(ap).mean() > 0.9
    ok = np.isfinite(rx) & np.isfinite(ap)
    assert (rx[ok] >= w[ok]).all() and (ap[ok] >= rx[ok]).all() and (ap[ok] - w[ok] < 1_000_000).all()  # the right record matched (no timing claim)
    assert np.isfinite(c["measured_deg"][sent]).mean() > 0.9
    assert np.isfinite(c["true_deg"][sent]).mean() > 0.9   # none past the recording's end
    sm = log.meta["summary"]
    assert sm["end_reason"] == "source ended" and sm["e2e_ends_at"] == "apply"
    assert len(log) == sm["targets_sent"] + sm["stale"] + sm["targets_held"] + sm["not_sent_safe"]
    assert log.meta["counters"]["event_enabled"] == 1
    assert dev.get("state") == 0           # left disabled
    check_steal(tmp_path / "rt", log, r.stdout)

    sim = _sim(tmp_path, "sim-py")
    try:
        p = run_python("run", "--bundle", BUNDLE, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                       "--log", tmp_path / "py", "--quiet")
    finally:
        sim.stop()
    assert p.returncode == 0, p.stderr
    py = load_session(tmp_path / "py").columns
    mine = {int(s): a for s, a, act in zip(c["sample_index"], c["angle_deg"], c["action"]) if act == "sent"}
    theirs = {int(s): a for s, a, act in zip(py["sample_index"], py["angle_deg"], py["action"]) if act == "sent"}
    common = sorted(set(mine) & set(theirs))
    assert len(common) >= 0.9 * min(len(mine), len(theirs)) and len(common) >= 20
    diff = np.abs(np.array([mine[s] - theirs[s] for s in common]))
    assert diff.max() < 1e-3, (diff.max(), common[int(np.argmax(diff))])


def _device_status(spec):
    from gaitcast.link import open_link

    with open_link(spec) as link:
        return link.get_status()


def test_sigterm_disables_and_a_killed_host_trips_the_device_watchdog(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data", repeats=4)
    args = ["--bundle", BUNDLE, "--source", f"replay:{rec}", "--quiet"]
    sim = _sim(tmp_path, "sim")
    try:
        p = start_rt(rt_exe, rt_env, *args, "--sink", sim.sink_spec, "--log", tmp_path / "s1")
        time.sleep(2.5)
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=30)
        assert p.returncode == 0, err
        meta = json.loads((tmp_path / "s1" / "session.json").read_text())
        assert meta["summary"]["end_reason"] == "stopped by signal"
        assert meta["summary"]["targets_sent"] >= 20
        assert _device_status(sim.sink_spec).state == 0     # DISABLE reached the device: IDLE
    finally:
        sim.stop()

    # A fresh device: the compliant knee, left where the first session ended, may lie outside the
    # bundle's limits (0..70 deg, written before ENABLE), and the firmware then refuses ENABLE.
    sim = _sim(tmp_path, "sim2")
    try:
        p = start_rt(rt_exe, rt_env, *args, "--sink", sim.sink_spec, "--device-log", sim.target_log,
                     "--log", tmp_path / "s2")
        time.sleep(2.5)
        p.kill()                                            # no DISABLE: the device must notice alone
        p.communicate(timeout=10)
        time.sleep(0.4)                                     # > the device's 150 ms watchdog
        st = _device_status(sim.sink_spec)
        n_after = len((tmp_path / "sim2" / "device_targets.csv").read_text().splitlines())
    finally:
        sim.stop()
    assert st.state == 2 and st.faults & 1                  # SAFE, watchdog bit
    assert n_after >= 20                                    # it was tracking targets until killed
    # The killed session still left a readable log (rows flushed at least once a second).
    assert len(load_session(tmp_path / "s2")) >= 10


def test_device_silence_and_corruption_are_handled_and_logged(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data", repeats=2)
    sim = _sim(tmp_path, "sim", faults=["--silence", "1.5:0.6", "--corrupt-rate", "0.003", "--seed", "3"])
    try:
        r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{rec}", "--sink", sim.sink_spec,
                   "--log", tmp_path / "s", "--quiet")
    finally:
        sim.stop()
    assert r.returncode == 0, r.stderr
    log = load_session(tmp_path / "s")
    kinds = [e["kind"] for e in log.meta["events"]]
    assert "device_silent" in kinds                          # silence: LOST, STATUS probes ...
    i = kinds.index("device_silent")
    assert "device_back" in kinds[i:]                        # ... it answers again ...
    assert kinds.count("enabled") >= 2                       # ... and is re-enabled
    errs = {e.get("error") for e in log.meta["events"] if e["kind"] == "link_errors"}
    assert errs & {"crc", "frame", "garbage_bytes", "lost"} or "device_rx_errors" in kinds
    c = log.columns
    lo, hi, rate = _limits()
    a = c["angle_deg"][c["action"] == "sent"]
    assert (a >= lo - 1e-6).all() and (a <= hi + 1e-6).all()
    # While the device was lost nothing was sent: rows then are "safe".
    assert (c["action"] == "safe").sum() >= 5


def test_a_source_stall_holds_then_goes_safe_and_recovers(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data", repeats=2)
    sim = _sim(tmp_path, "sim")
    try:
        r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{rec}?stall=1.5:0.9", "--sink",
                   sim.sink_spec, "--log", tmp_path / "s", "--quiet")
    finally:
        sim.stop()
    assert r.returncode == 0, r.stderr
    log = load_session(tmp_path / "s")
    kinds = [e["kind"] for e in log.meta["events"]]
    for k in ("source_stall", "hold", "safe_state", "source_resumed"):
        assert k in kinds, (k, kinds)
    assert kinds.count("enabled") >= 2
    c = log.columns
    assert (c["action"] == "held").sum() >= 3                 # the last target repeated, flagged HELD
    assert (c["flags"][c["action"] == "held"] == 8).all()
    assert (c["action"] == "stale").sum() >= 5                # the backlog after the stall is not sent


def test_refusals_name_the_problem_and_exit_nonzero(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data")
    # A bundle whose model file does not match its manifest's hash.
    bad = tmp_path / "bad-bundle"
    shutil.copytree(BUNDLE, bad)
    raw = bytearray((bad / "model.onnx").read_bytes())
    raw[-1] ^= 0xFF
    (bad / "model.onnx").write_bytes(bytes(raw))
    r = run_rt(rt_exe, rt_env, "--bundle", bad, "--source", f"replay:{rec}", "--log", tmp_path / "s")
    assert r.returncode == 3 and "altered" in r.stderr and "re-export" in r.stderr, r.stderr
    # A source with the wrong channel count, and one at the wrong rate.
    two = recording_csv(tmp_path / "data2", channels=("RF", "VL"))
    r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{two}", "--log", tmp_path / "s")
    assert r.returncode == 3 and "2 channels" in r.stderr and "expects 3" in r.stderr, r.stderr
    r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", "raw:stdin?channels=3&fs=1000", "--log", tmp_path / "s")
    assert r.returncode == 3 and "sampling rate" in r.stderr and "resample" in r.stderr, r.stderr
    # A device that does not answer: a pty nobody serves. Nothing but the STATUS request is written.
    master, slave = os.openpty()
    try:
        os.set_blocking(master, False)
        r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{rec}", "--sink",
                   f"uart:{os.ttyname(slave)}", "--log", tmp_path / "s")
        try:
            written = os.read(master, 4096)
        except BlockingIOError:
            written = b""
    finally:
        os.close(master)
        os.close(slave)
    assert r.returncode == 3 and "does not answer" in r.stderr and "running and on this port" in r.stderr, r.stderr
    assert written == bytes.fromhex("AA 01 05 50 A5 BB")     # GET_STATUS, never ENABLE
    r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE)
    assert r.returncode == 2 and "--source" in r.stderr
