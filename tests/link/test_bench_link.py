"""`gaitcast bench link` runs end to end and writes the figures it promises (values not judged)."""
import json

from gaitcast.cli import main


def test_bench_link_json(tmp_path):
    out = tmp_path / "link.json"
    assert main(["bench", "link", "--n", "20", "--period-ms", "2", "--cases", "uart,slcan",
                 "--json", str(out)]) == 0
    f = json.loads(out.read_text())
    for key in ("uart_p99_ms", "slcan_p99_ms", "uart_p50_ms", "slcan_max_ms"):
        assert f[key] > 0
    assert f["uart_p50_ms"] <= f["uart_p99_ms"] <= f["uart_max_ms"]


def test_bench_link_rejects_bad_cases(capsys):
    assert main(["bench", "link", "--cases", "uart,wifi"]) == 2
    assert "unknown case" in capsys.readouterr().err
