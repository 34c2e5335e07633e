"""Session log: written rows read back exactly; broken logs are refused with the reason."""
import json
import math

import numpy as np
import pytest

from gaitcast.online.errors import SessionLogError
from gaitcast.online.session_log import COLUMNS, SessionLogWriter, load_session


def test_roundtrip(tmp_path):
    w = SessionLogWriter(tmp_path / "s", {"horizon_ms": 50.0, "period_ms": 50.0, "sink": "none"})
    for i in range(5):
        w.row(seq=i, sample_index=100 * (i + 1), t_stream_s=0.05 * (i + 1), angle_deg=10.5 + i,
              flags=0, t_arrival_us=10_000_000_000 + i, t_written_us=None if i == 3 else 1 + i,
              measured_deg=float("nan"), action="sent" if i != 3 else "held")
    w.event("stall", 123, gap_ms=250.0)
    w.close({"targets_sent": 4})
    log = load_session(tmp_path / "s")
    assert len(log) == 5 and log.horizon_ms == 50.0
    assert log.columns["seq"].tolist() == [0, 1, 2, 3, 4]
    assert log.columns["t_arrival_us"][4] == 10_000_000_004        # exact in float64
    assert math.isnan(log.columns["t_written_us"][3]) and math.isnan(log.columns["measured_deg"][0])
    assert log.columns["action"].tolist() == ["sent", "sent", "sent", "held", "sent"]
    assert log.meta["events"] == [{"kind": "stall", "t_us": 123, "gap_ms": 250.0}]
    assert log.meta["summary"] == {"targets_sent": 4}


def test_rows_are_readable_before_close(tmp_path):
    w = SessionLogWriter(tmp_path, {"horizon_ms": 50.0}, flush_s=0.0)
    w.row(seq=1, angle_deg=3.0)
    assert len(load_session(tmp_path)) == 1
    w.close()


def test_unknown_column_is_refused(tmp_path):
    w = SessionLogWriter(tmp_path, {})
    with pytest.raises(SessionLogError, match="unknown session log column"):
        w.row(angle=1.0)
    w.close()


def test_missing_folder_names_the_fix(tmp_path):
    with pytest.raises(SessionLogError, match="gaitcast run --log DIR"):
        load_session(tmp_path / "nothing")


def test_foreign_csv_is_refused(tmp_path):
    (tmp_path / "session.csv").write_text("a,b\n1,2\n")
    with pytest.raises(SessionLogError, match="header does not match"):
        load_session(tmp_path)


def test_truncated_row_is_refused_with_its_line(tmp_path):
    w = SessionLogWriter(tmp_path, {})
    w.row(seq=1)
    w.close()
    with open(tmp_path / "session.csv", "a") as fh:
        fh.write("1,2,3\n")
    with pytest.raises(SessionLogError, match="line 3"):
        load_session(tmp_path)


def test_other_format_version_is_refused(tmp_path):
    w = SessionLogWriter(tmp_path, {})
    w.close()
    meta = json.loads((tmp_path / "session.json").read_text())
    meta["format"] = "gaitcast-session/99"
    (tmp_path / "session.json").write_text(json.dumps(meta))
    with pytest.raises(SessionLogError, match="format"):
        load_session(tmp_path)
