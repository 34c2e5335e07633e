"""Latency bookkeeping: stages, totals, lead time, missed deadlines and send jitter."""
import math

import numpy as np
import pytest

from gaitcast.clock import WRAP, unwrap32
from gaitcast.online.latency import Summary, latency_summary, missed_deadlines, send_jitter_ms, stage_ms


def _rows(n=100, period_us=50_000, jitter_us=None, wire_us=400, apply_us=600):
    k = np.arange(n)
    arrival = 10_000_000 + k * period_us + (jitter_us if jitter_us is not None else 0)
    return {
        "t_arrival_us": arrival.astype(float),
        "t_handover_us": arrival + 100.0,
        "t_ready_us": arrival + 1100.0,
        "t_written_us": arrival + 1200.0,
        "t_rx_us": arrival + 1200.0 + wire_us,
        "t_apply_us": arrival + 1200.0 + wire_us + apply_us,
    }


def test_stages_and_total_are_differences_of_stamps():
    r = _rows()
    r["compute_us"] = np.full(100, 700.0)
    st = stage_ms(r)
    assert np.allclose(st["queue"], 0.1) and np.allclose(st["compute"], 0.7) and np.allclose(st["wait"], 0.3)
    assert np.allclose(st["send"], 0.1) and np.allclose(st["wire"], 0.4)
    assert np.allclose(st["device"], 0.6) and np.allclose(st["total"], 2.2)


def test_total_falls_back_to_rx_without_apply():
    r = _rows()
    r["t_apply_us"] = np.full(100, np.nan)
    s = latency_summary(r, horizon_ms=50, period_ms=50)
    assert s["e2e_p50_ms"] == pytest.approx(1.6) and s["e2e_ends_at"] == "rx"
    assert s["stages_ms"]["device"]["n"] == 0


def test_summary_percentiles_lead_time_and_no_misses():
    r = _rows()
    r["t_rx_us"][7] += 3000   # one slow frame: 3 ms more on the wire
    r["t_apply_us"][7] += 3000
    s = latency_summary(r, horizon_ms=50, period_ms=50)
    assert s["e2e_p50_ms"] == pytest.approx(2.2)
    assert s["e2e_max_ms"] == pytest.approx(5.2)
    assert s["lead_time_ms"] == pytest.approx(50 - 2.2)
    assert s["lead_time_min_ms"] == pytest.approx(50 - 5.2)
    assert s["missed_deadlines"] == 0
    assert s["send_jitter_ms"]["max"] == pytest.approx(0.0)


def test_total_ends_at_the_reply_without_device_clock():
    r = _rows()
    r["t_apply_us"] = r["t_rx_us"] = np.full(100, np.nan)
    r["t_reply_us"] = r["t_written_us"] + 900
    s = latency_summary(r, 50, 50)
    assert s["e2e_ends_at"] == "reply" and s["e2e_p50_ms"] == pytest.approx(2.1)


def test_policy_rows_are_not_deadline_misses():
    r = _rows(6)
    r["action"] = np.array(["sent", "stale", "held", "safe", "sent", "sent"], dtype=object)
    r["t_written_us"][1] = r["t_written_us"][3] = np.nan       # stale and safe rows are not sent
    s = latency_summary(r, 50, 50)
    assert s["missed_deadlines"] == 1                          # only the stale one
    assert s["stages_ms"]["total"]["n"] == 3                   # latency over sent targets only


def test_missed_deadlines_count_late_unsent_and_skipped():
    r = _rows(10)
    r["t_written_us"][3] = r["t_arrival_us"][3] + 60_000   # written after the next window's data
    r["t_written_us"][5] = np.nan                          # never written
    m = missed_deadlines(r["t_arrival_us"], r["t_written_us"], 50)
    assert m.tolist() == [i in (3, 5) for i in range(10)]
    assert latency_summary(r, 50, 50, skipped_boundaries=2)["missed_deadlines"] == 4


def test_send_jitter_against_the_grid():
    t = 1_000_000 + np.arange(6) * 50_000.0
    t[2] += 1500    # 1.5 ms late
    t[4] -= 700     # 0.7 ms early
    j = send_jitter_ms(t, 50)
    assert j == pytest.approx([0, 0, 1.5, 0, -0.7, 0])
    s = latency_summary({"t_written_us": t, "t_arrival_us": t - 1000}, 50, 50)
    assert s["send_jitter_ms"]["max"] == pytest.approx(1.5)


def test_summary_of_nothing_is_nan_not_zero():
    s = Summary.of([np.nan, np.nan])
    assert s.n == 0 and math.isnan(s.p99)
    out = latency_summary({}, 50, 50)
    assert math.isnan(out["e2e_p99_ms"]) and math.isnan(out["lead_time_ms"])


def test_percentile_reports_an_observed_value():
    s = Summary.of(list(range(1, 101)))
    assert (s.p50, s.p99, s.max) == (50, 99, 100)


@pytest.mark.parametrize("host", [5, WRAP - 3, WRAP + 7, 3 * WRAP + 123456])
@pytest.mark.parametrize("delta", [0, 1500, -2000, 30_000_000])
def test_unwrap32_recovers_the_full_time(host, delta):
    full = host + delta
    assert unwrap32(full % WRAP, host) == full
