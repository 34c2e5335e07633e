"""The raw-sample stream an amplifier driver writes (little-endian float32 frames of C channels),
on stdin and on a loopback TCP socket: the same samples give the same targets as their replay."""
import socket
import subprocess
import time

import numpy as np

from rt_util import BUNDLE, recording_csv, run_rt, start_rt
from gaitcast.online.session_log import load_session


def _samples(csv_path):
    x = np.genfromtxt(csv_path, delimiter=",", comments="#", skip_header=2, dtype=np.float64)
    return x[:, 1:4].astype("<f4")        # time, RF, VL, BF, knee -> the three EMG columns


def _feed(write, x, block=5, fs=500.0):
    t0 = time.monotonic()
    for k in range(0, x.shape[0], block):
        time.sleep(max(0.0, t0 + (k + block) / fs - time.monotonic()))   # an amplifier's pace
        write(x[k:k + block].tobytes())


def _sent(folder):
    c = load_session(folder).columns
    return {int(s): a for s, a, act in zip(c["sample_index"], c["angle_deg"], c["action"]) if act == "sent"}


def test_raw_tcp_stream_gives_the_replays_targets(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data")
    r = run_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"replay:{rec}", "--log", tmp_path / "replay", "--quiet")
    assert r.returncode == 0, r.stderr
    with socket.socket() as s:             # a free port on loopback
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = start_rt(rt_exe, rt_env, "--bundle", BUNDLE, "--source", f"raw:tcp:{port}?channels=3&fs=500&names=RF,VL,BF",
                 "--log", tmp_path / "raw", "--quiet")
    for _ in range(100):
        try:
            conn = socket.create_connection(("127.0.0.1", port))
            break
        except ConnectionRefusedError:
            time.sleep(0.05)
    else:
        p.kill()
        raise AssertionError("gaitcast-rt did not listen on 127.0.0.1:%d: %s" % (port, p.communicate()[1]))
    with conn:
        _feed(conn.sendall, _samples(rec))
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    a, b = _sent(tmp_path / "replay"), _sent(tmp_path / "raw")
    common = sorted(set(a) & set(b))
    assert len(common) >= 0.9 * len(a) and len(common) >= 20
    assert max(abs(a[s] - b[s]) for s in common) < 1e-5
    assert load_session(tmp_path / "raw").meta["source"] == f"raw:tcp:127.0.0.1:{port}"


def test_raw_stdin_stream(tmp_path, rt_exe, rt_env):
    rec = recording_csv(tmp_path / "data", repeats=1)
    p = subprocess.Popen([str(rt_exe), "--bundle", str(BUNDLE), "--source", "raw:stdin?channels=3&fs=500", "--log",
                          str(tmp_path / "raw"), "--quiet"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=rt_env)

    def write(b):
        p.stdin.write(b)
        p.stdin.flush()

    _feed(write, _samples(rec))
    p.stdin.close()                        # end of stream: the session ends, the log is closed
    p.stdin = None
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    log = load_session(tmp_path / "raw")
    assert log.meta["summary"]["end_reason"] == "source ended"
    assert (log.columns["action"] == "sent").sum() >= 20
