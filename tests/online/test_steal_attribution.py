"""Per-miss steal attribution: the sampler reads /proc/stat's steal columns (a fake file here), each
missed deadline gets its host-time interval, and the steal counted across that interval decides."""
import os
import time

import numpy as np

from gaitcast.online.steal_attribution import (StealSampler, attribute, attribution_summary,
                                               miss_intervals, session_steal, steal_note)

HZ = os.sysconf("SC_CLK_TCK")


def _write(path, total, cpu0, cpu1):
    """Rewrite in place with fixed-width numbers (never truncated: the sampler keeps it open)."""
    text = (f"cpu  10 0 5 100 0 0 0 {total:6d} 0 0\ncpu0 5 0 2 50 0 0 0 {cpu0:6d} 0 0\n"
            f"cpu1 5 0 3 50 0 0 0 {cpu1:6d} 0 0\nintr 123\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    os.pwrite(fd, text, 0)
    os.close(fd)


def _run_sampler(tmp_path, stat, cpu, steps, period_s=0.005):
    """Run the sampler process over a fake stat file, rewriting it between steps."""
    s = StealSampler(tmp_path / "steal.txt", cpu=cpu, path=str(stat), period_s=period_s).start()
    for values in steps:
        _write(stat, *values)
        time.sleep(0.15)
    s.stop()
    return s


def test_sampler_process_reads_the_loop_cpus_steal_from_the_kept_open_file(tmp_path):
    stat = tmp_path / "stat"
    _write(stat, 10, 4, 6)
    s = _run_sampler(tmp_path, stat, 1, [(10, 4, 6), (13, 4, 9)])   # rewritten in place: re-read at offset 0
    got = s.samples()
    assert got["t_us"].size >= 4 and np.all(np.diff(got["t_us"]) > 0)
    assert set(got["total_ms"].tolist()) == {10 * 1000 / HZ, 13 * 1000 / HZ}
    assert set(got["loop_ms"].tolist()) == {6 * 1000 / HZ, 9 * 1000 / HZ}
    assert np.all(np.diff(got["loop_ms"]) >= 0)
    c = s.cost()
    assert c["samples"] == got["t_us"].size and c["cpu_ms"] > 0 and c["period_ms"] == 5.0
    assert "error" not in c and c["policy"] in ("SCHED_FIFO 1", "SCHED_OTHER")
    # host times on the session's clock (CLOCK_MONOTONIC, µs)
    assert abs(int(got["t_us"][-1]) - time.monotonic_ns() // 1000) < 60_000_000


def test_start_returns_once_the_first_sample_is_written(tmp_path):
    """A session's first deadlines are covered however slowly the child interpreter starts."""
    stat = tmp_path / "stat"
    _write(stat, 10, 4, 6)
    s = StealSampler(tmp_path / "steal.txt", cpu=1, path=str(stat), period_s=0.5).start()
    try:
        rows = [ln for ln in (tmp_path / "steal.txt").read_text().splitlines() if ln and not ln.startswith("#")]
        assert len(rows) >= 1, (tmp_path / "steal.txt").read_text()
    finally:
        s.stop()


def test_session_steal_is_the_first_to_last_sample_difference(tmp_path):
    stat = tmp_path / "stat"
    _write(stat, 10, 4, 6)
    s = _run_sampler(tmp_path, stat, 1, [(10, 4, 6), (38, 4, 34)])
    d = session_steal(s.samples())
    assert d == {"host_steal_ms": round(28 * 1000 / HZ, 1), "loop_cpu_steal_ms": round(28 * 1000 / HZ, 1)}
    assert session_steal({**s.samples(), "loop_ms": None}) == {"host_steal_ms": round(28 * 1000 / HZ, 1)}
    assert session_steal(None) == {}
    assert session_steal({"t_us": np.array([5]), "total_ms": np.array([1.0]), "loop_ms": None}) == {}


def test_sampler_of_all_cpus_only(tmp_path):
    stat = tmp_path / "stat"
    _write(stat, 7, 3, 4)
    s = _run_sampler(tmp_path, stat, None, [(7, 3, 4)])
    got = s.samples()
    assert got["loop_ms"] is None and set(got["total_ms"].tolist()) == {7 * 1000 / HZ}


def test_sampler_without_steal_figures_records_nothing_and_says_why(tmp_path):
    odd = tmp_path / "stat"
    odd.write_text("cpu  1 2 3\nintr 1\n")
    s = StealSampler(tmp_path / "a.txt", cpu=0, path=str(odd)).start()
    time.sleep(0.2)
    s.stop()
    assert s.samples()["t_us"].size == 0 and "no steal figure" in s.cost()["error"]
    missing = StealSampler(tmp_path / "b.txt", path=str(tmp_path / "absent")).start()
    missing.stop()
    assert missing.cost()["samples"] == 0 and "cannot read" in missing.cost()["error"]


def _row(action, arr, ready, written=None, hand=None, data=None, idx=0):
    return {"action": action, "sample_index": idx, "compute_us": 2000, "t_arrival_us": arr, "t_handover_us": hand or arr + 10,
            "t_ready_us": ready, "t_written_us": written, "_t_data_us": data if data is not None else arr}


PERIOD, MARGIN = 50_000, 5_000


def test_miss_intervals_cover_late_stale_and_skipped_boundaries():
    rows = [
        _row("sent", 0, 3_000, 3_200, idx=1),                           # on time
        _row("sent", 50_000, 101_000, 101_500, idx=2),                  # written 51.5 ms after arrival: late
        _row("stale", 150_000, 190_000, data=120_000, idx=3),           # data due 120 ms: stale
        _row("sent", 250_000, 372_000, 372_400, hand=250_010, idx=4),   # a 122 ms cycle: overrun, late
        _row("held", 300_000, None, 300_100, idx=5),                    # the policy's: not a deadline
    ]
    m = miss_intervals(rows, PERIOD, MARGIN, skipped=4)
    kinds = [x["kind"] for x in m]
    assert kinds == ["late", "stale", "late", "skipped", "skipped", "skipped", "skipped"]
    assert (m[0]["t0_us"], m[0]["t1_us"]) == (50_000, 101_500)
    assert (m[1]["t0_us"], m[1]["t1_us"]) == (120_000, 190_000)      # from when the data was due
    assert m[1]["data_late_ms"] == 30.0 and m[0]["data_late_ms"] == 0.0
    # the overrun row places floor((122.39 - 55) / 50) + 1 = 2 of the 4 skipped boundaries; the
    # 51.5 ms row (over a period, under period + margin) is no overrun; two stay without a time
    assert [x["sample_index"] for x in m[3:]] == [4, 4, None, None]
    assert m[3]["t0_us"] == 250_010 and m[3]["t1_us"] == 372_400
    assert np.isnan(m[5]["t0_us"])


def test_attribute_counts_steal_across_each_bracket():
    samples = {"t_us": np.array([0, 20_000, 40_000, 60_000, 80_000, 100_000, 200_000]),
               "total_ms": np.array([0, 0, 0, 40, 40, 40, 50.0]),
               "loop_ms": np.array([0, 0, 0, 30, 30, 30, 30.0])}
    misses = [{"kind": "late", "t0_us": 30_000, "t1_us": 35_000},      # steal counted at 60 ms
              {"kind": "late", "t0_us": 65_000, "t1_us": 70_000},      # nothing after 60 ms
              {"kind": "stale", "t0_us": 110_000, "t1_us": 150_000},   # other CPU only
              {"kind": "skipped", "t0_us": float("nan"), "t1_us": float("nan")},
              {"kind": "late", "t0_us": -5, "t1_us": 10}]              # before the first sample
    a = attribute(misses, samples, slack_us=20_000, period_us=20_000)
    assert [(x["loop_cpu_steal_ms"], x["host_steal_ms"], x["steal"]) for x in a] == [
        (30.0, 40.0, True), (0.0, 0.0, False), (0.0, 10.0, False), (None, None, None), (None, None, None)]
    # the third bracket (100 -> 200 ms) has a 100 ms hole in the samples: a stall; the others not
    assert [(x["sampler_gap_ms"], x["stall"]) for x in a] == [
        (20.0, False), (20.0, False), (100.0, True), (None, None), (None, None)]
    # without the loop's CPU (not pinned), all CPUs decide
    b = attribute(misses[:3], {**samples, "loop_ms": None})
    assert [x["steal"] for x in b] == [True, False, True]
    # a miss at the very end brackets to the closing sample
    c = attribute([{"kind": "late", "t0_us": 150_000, "t1_us": 199_000}], samples)
    assert c[0]["host_steal_ms"] == 10.0


def test_summary_fields_and_the_printed_note():
    def miss(kind, loop, host, steal, stall):
        return {"kind": kind, "sample_index": 1, "t0_us": 1.0, "t1_us": 2.0, "loop_cpu_steal_ms": loop,
                "host_steal_ms": host, "steal": steal, "sampler_gap_ms": 20.0, "stall": stall}

    att = [miss("late", 30.0, 40.0, True, False), miss("stale", 0.0, 10.0, False, False),
           miss("stale", 0.0, 0.0, False, True), miss("late", 0.0, 0.0, False, False),
           {**miss("skipped", None, None, None, None), "t0_us": float("nan"), "t1_us": float("nan")}]
    s = attribution_summary(att, {"samples": 5}, keep=4)
    assert (s["missed_deadlines_during_steal"], s["missed_deadlines_during_host_steal"],
            s["missed_deadlines_during_stall"], s["missed_deadlines_unexplained"],
            s["missed_deadlines_steal_unknown"]) == (1, 2, 1, 1, 1)
    assert len(s["steal_attribution"]["misses"]) == 4 and s["steal_attribution"]["misses_left_out"] == 1
    assert s["steal_attribution"]["misses"][0]["t0_us"] == 1
    note = steal_note({"missed_deadlines": 5, **s})
    assert note == (" (1 while the hypervisor stole the loop's CPU, 2 with steal on any CPU, 1 in a stall "
                    "of the sampler's CPU; 1 with neither, 1 not placed)")
    assert steal_note({"missed_deadlines": 0, **s}) == ""
