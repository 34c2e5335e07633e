"""gaitcast.Runtime (C++) on the checked-in bundles: parity with the offline pipeline for any block
split, the bad-sample hold policy (C++ and Python agree), input errors, the fixed-period loop."""
import json
import time

import numpy as np
import pytest

import gaitcast
from gaitcast.errors import DataError
from gaitcast.predict import offline_predict, onnx_functions
from gaitcast.runtime import FLAGS, PREDICTION_FIELDS, Runtime, flag_names

from runtimehelpers import DATA, fixture_recording, read_expected


def feed(rt, raw, rng, max_block):
    out, pos = [], 0
    while pos < len(raw):
        k = int(rng.integers(0, max_block + 1))
        out.append(rt.process(raw[pos:pos + k]))
        pos += k
    return np.concatenate(out)


@pytest.mark.parametrize("name", ["decoupled", "direct"])
def test_any_block_split_matches_the_offline_pipeline(name):
    raw, exp = fixture_recording(), read_expected(name)
    rt = gaitcast.Runtime(DATA / name)
    for seed, max_block in [(0, 3), (1, 60), (2, 900)]:
        rt.reset()
        p = feed(rt, raw, np.random.default_rng(seed), max_block)
        np.testing.assert_array_equal(p["sample_index"], exp["sample_index"].astype(np.int64))
        for f in ("angle_deg", "raw_angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end"):
            np.testing.assert_allclose(p[f], exp[f], rtol=1e-5, atol=1e-5, equal_nan=True, err_msg=f)
        np.testing.assert_array_equal(p["flags"], exp["flags"].astype(np.uint32))
    assert set(PREDICTION_FIELDS) >= {"sample_index", "angle_deg", "pattern", "mu", "sigma", "phase_start",
                                      "phase_end", "flags", "filter_ns", "timing_ns", "masking_ns", "model_ns",
                                      "safety_ns", "total_ns"}
    assert (p["total_ns"] >= p["model_ns"]).all() and (p["model_ns"] > 0).all()
    h = rt.histograms()
    assert set(h) == {"filter", "timing", "masking", "model", "safety", "total", "cpu"}
    assert (p["cpu_ns"] > 0).all()
    assert h["total"]["count"] == rt.counters()["predictions"]
    assert h["total"]["p50_ns"] <= h["total"]["p99_ns"] <= h["total"]["p999_ns"] <= h["total"]["max_ns"]


def test_bad_samples_flagged_held_and_python_agrees():
    """NaN, a flat stretch and a saturated stretch: C++ and the offline Python pipeline give the same
    flags and the same held angles; the hold ends once a full window (L samples) is clean again."""
    raw = fixture_recording().copy()
    man = json.loads((DATA / "decoupled" / "manifest.json").read_text())
    man["quality"]["saturation_abs"] = 5e-4  # set in a copy of the bundle below
    raw[300, 0] = np.nan
    raw[700:720, 1] = raw[700, 1]  # 20 equal samples at 500 Hz = 40 ms > flat_s (25 ms)
    raw[1100:1103, 2] = 1e-3       # saturated
    import shutil
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        b = Path(d) / "b"
        shutil.copytree(DATA / "decoupled", b)
        (b / "manifest.json").write_text(json.dumps(man))
        rt = gaitcast.Runtime(b)
        p = feed(rt, raw, np.random.default_rng(4), 40)
        ref = offline_predict(man, raw, *onnx_functions(b))
    np.testing.assert_array_equal(p["flags"], ref["flags"])
    np.testing.assert_allclose(p["angle_deg"], ref["angle_deg"], atol=1e-4)
    L = man["window"]["length"]
    e = p["sample_index"]
    for bad_start, bad_end, flag in [(300, 300, "NONFINITE_INPUT"), (712, 719, "FLAT"), (1100, 1102, "SATURATED")]:
        in_window = (e >= bad_start) & (e - L < bad_end)
        assert (p["flags"][in_window] & FLAGS["HELD"]).all(), flag
        first = np.flatnonzero(e >= bad_start)[0]
        assert p["flags"][first] & FLAGS[flag], (flag, flag_names(p["flags"][first]))
        # held = the last safe angle before the bad sample
        assert (p["angle_deg"][in_window] == p["angle_deg"][first - 1]).all()
        after = np.flatnonzero(e >= bad_end + L)[0]
        assert not p["flags"][after] & FLAGS["HELD"]
    c = rt.counters()
    assert c["nonfinite_samples"] == 1 and c["flat_events"] == 1 and c["saturated_samples"] == 3
    assert c["held"] == int(((p["flags"] & FLAGS["HELD"]) > 0).sum())


def test_gap_from_counter_and_timestamps():
    raw = fixture_recording()
    rt = gaitcast.Runtime(DATA / "direct")
    rt.process(raw[:500], first_counter=0, first_time_s=0.0)
    p = rt.process(raw[500:530], first_counter=520, first_time_s=520 / 500.0)  # 20 samples lost
    assert p["flags"][0] & FLAGS["GAP"] and p["flags"][0] & FLAGS["HELD"]
    assert rt.counters()["gaps"] == 1 and rt.counters()["missing_samples"] == 20
    p = rt.process(raw[530:600], first_time_s=(520 + 30 + 25) / 500.0)  # timestamps alone: 25 samples late
    assert rt.counters()["gaps"] == 2


def test_input_errors_name_the_problem():
    rt = gaitcast.Runtime(DATA / "decoupled")
    with pytest.raises(DataError, match=r"shape \(n, 3\).*RF.*got \(10, 2\)"):
        rt.process(np.zeros((10, 2), np.float32))
    with pytest.raises(DataError, match="shape"):
        rt.process(np.zeros(30, np.float32))
    assert len(rt.process(np.zeros((0, 3), np.float32))) == 0
    assert len(rt.process(np.zeros((100, 3)))) == 1  # float64 is converted


def test_loop_from_python_delivers_predictions_and_reports_realtime():
    raw = fixture_recording()
    rt = gaitcast.Runtime(DATA / "decoupled")
    got = []
    loop = rt.loop(sink=lambda rec: got.append(int(rec["sample_index"])), period_s=0.005, queue_s=4.0, realtime_priority=0)
    assert loop.push(raw) == len(raw)
    with loop:
        t0 = time.monotonic()
        while len(got) < 57 and time.monotonic() - t0 < 5:
            time.sleep(0.005)
    s = loop.stats()
    assert got == list(range(99, 1500, 25))
    assert s["predictions"] == 57 and s["cycles"] >= 1 and s["missed_cycles"] >= s["overruns"]
    assert s["realtime"] is False and s["realtime_note"] == "not requested"
    assert s["memory_locked"] is False and s["memory_note"] == "not requested"
    assert set(s["cycle"]) >= {"p50_ns", "p99_ns", "p999_ns", "max_ns"}
    assert set(s["stages"]) == {"filter", "timing", "masking", "model", "safety", "total", "cpu"}
    assert s["stages"]["total"]["count"] == 57 and s["output"]["count"] == 57


def test_loop_reports_when_realtime_scheduling_is_refused_or_granted():
    rt = gaitcast.Runtime(DATA / "direct")
    loop = rt.loop(period_s=0.002, realtime_priority=1)
    loop.run(2)
    s = loop.stats()
    assert s["cycles"] == 2
    # Either granted, or refused with the reason and the fix; never silent.
    assert s["realtime"] or ("SCHED_FIFO" in s["realtime_note"] and "CAP_SYS_NICE" in s["realtime_note"])


def test_dropping_a_running_loop_stops_it_without_deadlock():
    raw = fixture_recording()
    rt = gaitcast.Runtime(DATA / "direct")
    got = []
    loop = rt.loop(sink=lambda rec: got.append(1), period_s=0.002, queue_s=4.0, realtime_priority=0)
    loop.push(raw)
    loop.start()
    time.sleep(0.02)
    del loop  # the C++ thread is stopped and joined while it may be waiting for the GIL in the sink
    import gc

    gc.collect()
    n = len(got)
    time.sleep(0.02)
    assert len(got) == n and n > 0
