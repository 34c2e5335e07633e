"""Merging the simulator's per-target log (device receive/apply times) into session rows."""
from gaitcast.clock import WRAP
from gaitcast.online.device_log import merge_device_log, read_target_log


def _rows(base=10_000_000_000):
    return [{"seq": i + 1, "_t_emg": (base + i * 50_000) % WRAP, "t_arrival_us": base + i * 50_000,
             "t_written_us": base + i * 50_000 + 3000} for i in range(4)]


def test_uart_rows_match_by_seq_and_emg_time():
    rows = _rows()
    recs = [{"seq": r["seq"], "t_emg_us": r["_t_emg"], "t_rx_us": (r["t_written_us"] + 400) % WRAP,
             "t_apply_us": (r["t_written_us"] + 900) % WRAP} for r in rows]
    recs[2]["t_apply_us"] = None                    # superseded before a tick: no apply time
    recs.append({"seq": 2, "t_emg_us": 123, "t_rx_us": 5, "t_apply_us": 6})   # another session's seq 2
    assert merge_device_log(rows, recs, by_seq=True) == 4
    assert [r.get("t_apply_us") for r in rows] == [rows[0]["t_written_us"] + 900, rows[1]["t_written_us"] + 900,
                                                  None, rows[3]["t_written_us"] + 900]
    assert rows[0]["t_rx_us"] == rows[0]["t_written_us"] + 400     # unwrapped to the host's 64-bit time


def test_can_rows_match_in_time_order_and_skip_lost_frames():
    rows = _rows()
    # The device never received row 1's frame; a stray record precedes everything.
    recs = [{"seq": 0, "t_emg_us": None, "t_rx_us": (rows[0]["t_written_us"] - 10_000) % WRAP, "t_apply_us": None}]
    for i, r in enumerate(rows):
        if i != 1:
            recs.append({"seq": i, "t_emg_us": None, "t_rx_us": (r["t_written_us"] + 700) % WRAP,
                         "t_apply_us": (r["t_written_us"] + 1500) % WRAP})
    assert merge_device_log(rows, recs, by_seq=False) == 3
    assert "t_rx_us" not in rows[1] and rows[2]["t_rx_us"] == rows[2]["t_written_us"] + 700
    assert rows[3]["t_apply_us"] == rows[3]["t_written_us"] + 1500


def test_read_target_log_tolerates_a_cut_line(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("seq,t_emg_us,t_rx_us,t_apply_us\n1,2,3,4\n2,3,4,\n3,4,x")
    assert read_target_log(p) == [{"seq": 1, "t_emg_us": 2, "t_rx_us": 3, "t_apply_us": 4},
                                  {"seq": 2, "t_emg_us": 3, "t_rx_us": 4, "t_apply_us": None}]
    assert read_target_log(tmp_path / "missing.csv") == []
