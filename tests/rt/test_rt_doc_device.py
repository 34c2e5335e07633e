"""`gaitcast run` and gaitcast-rt against a device written from docs/protocol.md alone
(tests/rt/doc_device.py: no firmware core, no gaitcast.link), on the same recording and bundle.

What must match, and why:
- Every frame either host writes is valid by the document: the device counts no CRC, frame or
  garbage bytes, and no command is refused as unknown (NACK 1) or of the wrong size (NACK 2).
- The SET_TARGET `flags` byte is 0: §2 reserves it in v1 ("send 0").
- Both write the bundle's limits with the same SET_CONFIG before the first ENABLE.
- The session's command skeleton is the same: the commands that change the device's state, in
  order, each run of SET_TARGET collapsed to one (SET_CONFIG, CLEAR_FAULTS, ENABLE, targets,
  DISABLE): the safety protocol must not depend on which host runs. Where the device's watchdog
  tripped in a run (a host held up by a loaded machine), each skeleton is only checked against
  §3's recovery (CLEAR_FAULTS, then ENABLE). Queries (GET_STATUS, GET_CONFIG, PING)
  change nothing on the device (§2) and are left out: the telemetry threads ask STATUS once a
  second, so their count follows the wall clock, and gaitcast-rt asks STATUS once before anything
  else (its "device does not answer" refusal) where `gaitcast run` starts with CLEAR_FAULTS.
- The targets: each host's session log maps its wire seq to the sample index of the prediction;
  for every sample index both devices received, angle and velocity are equal within one wire
  unit (0.01 deg, 0.01 deg/s: the same float rounded on either side of a half). Not compared:
  seq numbers, t_emg_us (host clock) and how many targets each sent (a loaded machine may drop
  a stale prediction in one run and not the other), and the seed/probe targets, whose angle is
  the joint's measured angle at that moment.
"""
from __future__ import annotations

import json
import re
import struct

import numpy as np

from doc_device import NACK, SET_TARGET, DocDevice
from rt_util import BUNDLE, recording_csv, run_python, run_rt
from gaitcast.online.session_log import load_session


QUERIES = {"GET_STATUS", "GET_CONFIG", "PING"}
# The session as §3 allows it: limits, ENABLE, targets, and after a watchdog trip (a host held up
# over 150 ms by a loaded machine) the only way back, CLEAR_FAULTS then ENABLE; DISABLE at the end.
# A trip in the session's last moments may end it before the host re-enables (seen at load ~5).
SKELETON = (r"SET_CONFIG CLEAR_FAULTS ENABLE SET_TARGET"
            r"( WATCHDOG_TRIP( SET_TARGET)? CLEAR_FAULTS ENABLE SET_TARGET)*( WATCHDOG_TRIP( SET_TARGET)?)? DISABLE")


def _bundle_limits():
    m = json.loads((BUNDLE / "manifest.json").read_text())["safety"]
    return m["min_angle_deg"], m["max_angle_deg"], m["max_rate_deg_s"]


def _skeleton(frames) -> list[str]:
    """The commands that change the device's state, in order, each run of SET_TARGET as one."""
    out: list[str] = []
    for f in frames:
        if f.name in QUERIES or (f.name == "SET_TARGET" and out and out[-1] == "SET_TARGET"):
            continue
        out.append(f.name)
    return out


def _targets(frames, log_dir) -> dict[int, tuple[int, int]]:
    """sample index -> (angle, velocity) in wire units, for the log's sent rows."""
    c = load_session(log_dir).columns
    by_seq = {int(s): int(i) for s, i, a in zip(c["seq"], c["sample_index"], c["action"]) if a == "sent"}
    out = {}
    for f in frames:
        if f.cmd == SET_TARGET:
            seq, _t, angle, vel, _flags = struct.unpack(">HIhhB", f.payload)
            if seq in by_seq:
                out[by_seq[seq]] = (angle, vel)
    return out


# The knee starts at 30 deg, inside the joint limits (ENABLE is refused outside them, §3).
def _run(tmp_path, name, runner) -> tuple[list, DocDevice]:
    with DocDevice(start_angle_deg=30.0) as dev:
        r = runner(f"uart:{dev.path}", tmp_path / name)
        frames = dev.frames()
    assert r.returncode == 0, r.stderr
    return frames, dev


def test_both_hosts_send_the_same_frames_to_a_device_written_from_the_document(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data")
    args = ["--bundle", BUNDLE, "--source", f"replay:{rec}", "--quiet"]
    rt, rt_dev = _run(tmp_path, "rt", lambda sink, log: run_rt(rt_exe, rt_env, *args, "--sink", sink, "--log", log))
    py, py_dev = _run(tmp_path, "py", lambda sink, log: run_python("run", *args, "--sink", sink, "--log", log))

    for frames, dev in ((rt, rt_dev), (py, py_dev)):
        assert (dev.crc_errors, dev.frame_errors, dev.garbage_bytes) == (0, 0, 0)
        assert not [f for f in frames if f.answer == NACK and f.nack_reason in (1, 2)]
        flags = {f.payload[10] for f in frames if f.cmd == SET_TARGET}
        assert flags == {0}, f"SET_TARGET flags {sorted(flags)}: docs/protocol.md §2 reserves them (send 0)"
        assert sum(f.cmd == SET_TARGET and f.answer != NACK for f in frames) >= 40

    # Both write the bundle's limits (SET_CONFIG in IDLE, read back) before the first ENABLE.
    configs = {f.payload for frames in (rt, py) for f in frames if f.name == "SET_CONFIG"}
    assert configs == {struct.pack(">HhhH", 150, *(round(x * 100) for x in _bundle_limits()))}, configs
    for sk in (_skeleton(rt), _skeleton(py)):
        assert re.fullmatch(SKELETON, " ".join(sk)), sk
    if not any(f.name == "WATCHDOG_TRIP" for f in rt + py):
        assert _skeleton(rt) == _skeleton(py)

    mine, theirs = _targets(rt, tmp_path / "rt"), _targets(py, tmp_path / "py")
    common = sorted(set(mine) & set(theirs))
    assert len(common) >= 0.9 * min(len(mine), len(theirs)) and len(common) >= 40
    d = np.array([(mine[s][0] - theirs[s][0], mine[s][1] - theirs[s][1]) for s in common])
    assert np.abs(d).max() <= 1, (np.abs(d).max(axis=0), common[int(np.argmax(np.abs(d).max(axis=1)))])
