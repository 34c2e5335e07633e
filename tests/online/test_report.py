"""The report is drawn from the log alone, and its numbers are the bookkeeping's numbers."""
import json

import numpy as np
import pytest

from gaitcast.cli import main
from gaitcast.online.latency import latency_summary
from gaitcast.online.report import write_report
from gaitcast.online.session_log import SessionLogWriter, load_session


def _session(folder, n=200):
    w = SessionLogWriter(folder, {"horizon_ms": 50.0, "period_ms": 50.0, "bundle": "b", "source": "s",
                                  "sink": "uart:/dev/x", "counters": {"skipped_boundaries": 1}})
    rng = np.random.default_rng(1)
    t0 = 5_000_000_000
    for i in range(n):
        ts = 0.05 * (i + 12)
        true = 30 + 25 * np.sin(2 * np.pi * ts)
        a = t0 + i * 50_000 + int(rng.integers(0, 200))
        stale = i == 50
        w.row(seq=None if stale else i, sample_index=100 * (i + 12), t_stream_s=ts,
              angle_deg=true + rng.normal(0, 2), true_deg=true, t_arrival_us=a, t_handover_us=a + 50,
              t_ready_us=a + (60_000 if stale else 900), t_written_us=None if stale else a + 1000,
              t_rx_us=None if stale else a + 1400, t_apply_us=None if stale else a + 2000,
              measured_deg=None if stale else true - 1, action="stale" if stale else "sent")
    w.event("source_stall", t0 + 10, gap_ms=300.0)
    w.close()


def test_report_files_and_numbers(tmp_path):
    _session(tmp_path / "s")
    s = write_report(tmp_path / "s")
    for f in ("report.md", "angles.png", "latency.png", "deadlines.png", "summary.json"):
        p = tmp_path / "s" / f
        assert p.is_file() and p.stat().st_size > 0, f
    assert (tmp_path / "s" / "angles.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    log = load_session(tmp_path / "s")
    ref = latency_summary(log.columns, 50.0, 50.0, skipped_boundaries=1)
    assert s["e2e_p99_ms"] == ref["e2e_p99_ms"] == pytest.approx(2.0)
    assert s["missed_deadlines"] == 2          # one stale (never written) + one skipped boundary
    assert s["targets_sent"] == 199 and s["targets_held"] == 0 and s["telemetry_received"] == 199
    assert 1.0 < s["rmse_online"] < 3.0
    saved = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert saved["lead_time_ms"] == pytest.approx(48.0)
    md = (tmp_path / "s" / "report.md").read_text()
    assert "source_stall" in md and "![latency](latency.png)" in md


def test_report_command(tmp_path, capsys):
    _session(tmp_path / "s")
    assert main(["report", str(tmp_path / "s"), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "report.md").is_file()
    assert "missed deadlines 2" in capsys.readouterr().out


def test_report_of_a_missing_session_is_a_clear_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "none")]) == 2
    assert "session.csv" in capsys.readouterr().err
