"""The view's reading side without a session: a log that grows in pieces (half lines, half
records), is replaced at the end, and the sEMG flags (flat, saturated, repaired) on known input."""
import json
import math
import os

import numpy as np
import pytest

from gaitcast.online.latency import missed_deadlines
from gaitcast.online.live_log import EMG_HEADER, EmgLogWriter, JsonLinesWriter
from gaitcast.online.session_log import COLUMNS, SessionLogWriter, load_session
from gaitcast.view.emg import EmgStore
from gaitcast.view.follow import SessionFollower
from gaitcast.view.snapshot import FLAG_BITS, build


def _row(i, action="sent", late=False):
    t = 1_000_000 + i * 50_000
    return {"seq": i, "sample_index": 100 + 25 * i, "t_stream_s": 0.2 + 0.05 * i, "angle_deg": 10.0 + i,
            "phase_start": 0.1, "phase_end": 0.3, "flags": 0, "compute_us": 900,
            "t_arrival_us": t, "t_handover_us": t + 10, "t_ready_us": t + 1000,
            "t_written_us": t + (60_000 if late else 1200), "t_rx_us": t + 1500, "t_reply_us": t + 1700,
            "measured_deg": 9.5 + i, "device_state": 1, "device_faults": 0, "action": action}


def test_flag_bits_are_the_runtimes():
    pytest.importorskip("gaitcast._core")
    from gaitcast.runtime import FLAGS

    assert FLAG_BITS == dict(FLAGS)


def test_a_growing_log_is_read_row_by_row_with_half_lines_kept(tmp_path):
    w = SessionLogWriter(tmp_path, {"period_ms": 50.0, "horizon_ms": 50.0, "channels": ["a"]}, flush_s=0.0)
    f = SessionFollower(tmp_path)
    f.poll()
    assert len(f.rows) == 0 and f.meta["period_ms"] == 50.0
    w.row(**_row(0))
    w.row(**_row(1, late=True))
    w.row(**_row(2, action="held"))
    w._fh.flush()
    # a half-written line at the end waits for the rest
    with open(tmp_path / "session.csv", "a") as fh:
        fh.write("3,175,0.35")
    f.poll()
    assert len(f.rows) == 3
    assert f.rows.totals() == {"sent": 2, "held": 1, "stale": 0, "safe": 0, "missed": 1, "telemetry": 3}
    # the same count of missed deadlines as the session's own bookkeeping
    a = f.rows.tail(0, 3)
    sent = a["action"] == "sent"
    assert f.rows.totals()["missed"] == missed_deadlines(a["t_arrival_us"][sent], a["t_written_us"][sent], 50.0).sum()
    w.event("hold", 1_100_000, state="hold", reason="test")
    f.poll()
    assert [e["kind"] for e in f.events] == ["hold"]


def test_a_replaced_log_is_read_again_from_the_start(tmp_path):
    w = SessionLogWriter(tmp_path, {"period_ms": 50.0}, flush_s=0.0)
    for i in range(4):
        w.row(**_row(i))
    w._fh.flush()
    f = SessionFollower(tmp_path)
    f.poll()
    assert len(f.rows) == 4
    rows = [_row(i) | {"t_apply_us": _row(i)["t_rx_us"] + 300} for i in range(3)]
    w.rewrite(rows)                                  # as the session does at the end (atomic replace)
    w.close({"end_reason": "test"})
    f.poll()
    assert len(f.rows) == 3 and f.rows_changed == 1 and f.ended
    assert not math.isnan(f.rows.num["t_apply_us"][-1])
    assert len(load_session(tmp_path)) == 3


def test_emg_records_split_anywhere_are_reassembled(tmp_path):
    meta = {"emg_log": EmgLogWriter.describe(["a", "b"], 1000.0, "V"), "period_ms": 50.0}
    SessionLogWriter(tmp_path, meta)
    w = EmgLogWriter(tmp_path, 2, flush_s=0.0)
    x = np.arange(40, dtype=np.float32).reshape(20, 2)
    w.block(0, 1000, x[:10])
    w.block(10, 11000, x[10:])
    w.close()
    data = (tmp_path / "emg.bin").read_bytes()
    assert len(data) == 2 * EMG_HEADER.size + x.nbytes
    (tmp_path / "emg.bin").write_bytes(data[:7])     # the follower sees the file in three pieces
    got = []
    f = SessionFollower(tmp_path)
    f.emg_sink = lambda s, t, blk: got.append((s, t, blk.copy()))
    f.poll()
    with open(tmp_path / "emg.bin", "ab") as fh:
        fh.write(data[7:40])
    f.poll()
    with open(tmp_path / "emg.bin", "ab") as fh:
        fh.write(data[40:])
    f.poll()
    assert [(s, t) for s, t, _ in got] == [(0, 1000), (10, 11000)]
    np.testing.assert_array_equal(np.concatenate([b for *_, b in got]), x)


def test_emg_flags_flat_saturated_and_repaired():
    fs = 1000.0
    st = EmgStore(3, fs, quality={"flat_s": 0.025, "flat_eps": 0.0, "saturation_abs": 1.0})
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((2000, 3)) * 0.1).astype(np.float32)
    x[1000:1100, 0] = 0.25          # a stuck channel for 100 ms
    x[1500, 1] = 1.5                # one saturated sample
    x[1800:1803, 2] = np.nan        # three non-finite samples (the runtime repairs them)
    t = 0
    for i in range(0, 2000, 10):
        t += 10_000
        st.add(i, t, x[i:i + 10])
    v = st.view(t, 10.0, 0.0)
    flags = v["flags"]
    assert [f["flat"] for f in flags] == [True, False, False]
    assert [f["saturated"] for f in flags] == [False, True, False]
    assert [f["repaired"] for f in flags] == [0, 0, 3]
    # the envelope: a 100 ms moving RMS of the signal without its bin means, about 0.1 here
    env = np.array([q for q in v["env_q"][1] if q >= 0]) / 1000 * v["env_scale"][1]
    assert 0.07 < np.median(env) < 0.13
    # a second later every flag is down again
    for i in range(2000, 3200, 10):
        t += 10_000
        st.add(i, t, (rng.standard_normal((10, 3)) * 0.1).astype(np.float32))
    assert not any(f["flat"] or f["saturated"] or f["repaired"] for f in st.view(t, 10.0, 0.0)["flags"])


def test_saturation_is_not_judged_without_the_amplifier_range():
    st = EmgStore(1, 1000.0, quality={"saturation_abs": None})
    st.add(0, 20_000, np.full((20, 1), 1e9, np.float32))
    v = st.view(20_000, 10.0, 0.0)
    assert v["saturation_check"] is False and v["flags"][0]["saturated"] is False


def test_a_snapshot_is_strict_json_with_the_latest_row(tmp_path):
    w = SessionLogWriter(tmp_path, {"period_ms": 50.0, "horizon_ms": 50.0}, flush_s=0.0)
    for i in range(5):
        w.row(**_row(i))
    w._fh.flush()
    JsonLinesWriter(tmp_path / "status.jsonl").write({"t_us": 1_300_000, "state": "run",
                                                      "link_errors": {"crc": 2}, "targets_sent": 5})
    f = SessionFollower(tmp_path)
    f.poll()
    s = build(f, None, "live")
    json.dumps(s, allow_nan=False)
    assert s["latest"]["seq"] == 4 and s["latest"]["device_state"] == "ACTIVE"
    assert s["latest"]["total_ms"] == pytest.approx(1.5)                 # arrival -> rx
    assert s["policy"] == "run" and s["link_errors"] == {"crc": 2}
    assert s["counts"]["sent"] == 5 and s["latency"]["stages"]["total"]["n"] == 5
    assert len(s["series"]["predicted_deg"]) == 5
