"""`gaitcast bench online`: a few seconds over the UART pty with the runtime's fixture bundle and a
synthetic recording made for it; checks the figures' bookkeeping (never wall-clock thresholds) and
the errors for bad input."""
import json
import os
import subprocess
import sys
import time

import pytest

from session_fixtures import BUNDLE, need_runtime
from gaitcast.cli import main


def test_bench_online_over_uart_prints_and_writes_consistent_figures(tmp_path):
    need_runtime()
    js, out = tmp_path / "b.json", tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    p = subprocess.run([sys.executable, "-m", "gaitcast", "bench", "online", "--bundle", str(BUNDLE),
                        "--duration", "3", "--ref-hops", "50", "--json", str(js), "--out", str(out)],
                       capture_output=True, text=True, timeout=600, env=env)  # a hang guard, not a speed check
    assert p.returncode == 0, p.stderr
    f = json.loads(js.read_text())
    s = f["session"]
    assert f["link"] == "uart" and f["recording_kind"] == "synthetic" and f["duration_s"] == 3
    assert s["end_reason"] == "duration reached" and s["targets_sent"] > 10
    # every stage and the total, each counted over at most the targets sent
    assert set(s["stages_ms"]) == {"queue", "wait", "compute", "send", "wire", "device", "total"}
    for st in s["stages_ms"].values():
        assert 0 < st["n"] <= s["targets_sent"] and st["p50"] <= st["p99"] <= st["max"]
    assert s["lead_time_ms"] == pytest.approx(s["horizon_ms"] - s["e2e_p50_ms"])
    assert s["lead_time_p99_ms"] == pytest.approx(s["horizon_ms"] - s["e2e_p99_ms"])
    # the reference and the ratios come from the same run
    r = f["reference"]
    assert r["hops"] == 50 and r["p50"] <= r["p99"] <= r["max"]
    assert f["ratio_total_p99_to_hop_p99"] == pytest.approx(s["e2e_p99_ms"] / r["p99"])
    assert f["ratio_compute_p99_to_hop_p99"] == pytest.approx(s["stages_ms"]["compute"]["p99"] / r["p99"])
    # the goals are the figures compared with the thresholds
    g = f["goals"]
    assert g["total p99 <= 5 ms"] == (s["e2e_p99_ms"] <= 5.0)
    assert g["lead time at p99 >= 40 ms"] == (s["lead_time_p99_ms"] >= 40.0)
    assert g["no missed deadline in 3 s"] == (s["missed_deadlines"] == 0)
    # machine state
    m = f["machine"]
    t0, t1 = (time.strptime(m[k], "%Y-%m-%dT%H:%M:%SZ") for k in ("utc_start", "utc_end"))
    assert t0 <= t1 and len(m["load_avg_start"]) == 3 and len(m["load_avg_end"]) == 3
    assert m["loop_cpu"] == s["loop"]["cpu"] and m["loop_realtime"] == bool(s["loop"]["realtime"])
    # per-miss steal attribution, with its sampler's cost
    for k in ("during_steal", "during_host_steal", "during_stall", "unexplained", "steal_unknown"):
        assert 0 <= s[f"missed_deadlines_{k}"] <= s["missed_deadlines"]
    assert len(s["steal_attribution"]["misses"]) == s["missed_deadlines"]
    assert s["steal_attribution"]["sampler"]["samples"] >= 1
    # printed: the same figures, the ratio and the kept logs
    o = p.stdout
    for text in ("machine:", "total ", "lead time", "missed deadlines", "send jitter", "hypervisor steal",
                 "reference, same process", "ratio: total p99 / bare hop p99", "goal total p99"):
        assert text in o, text
    assert f"targets sent {s['targets_sent']}" in o
    assert (out / "session" / "session.json").is_file() and (out / "device" / "device_targets.csv").is_file()
    assert "hypervisor stole" in (out / "session" / "report.md").read_text()


@pytest.mark.parametrize("extra, message", [
    (["--duration", "0"], "--duration 0.0: give a positive number"),
    (["--duration", "nan"], "--duration nan"),
    (["--link", "spi"], "--link 'spi': use uart or can"),
    (["--recording", "S01/T1"], "--recording needs --data"),
    (["--data", "/nonexistent/x"], "--data /nonexistent/x: no such file"),
    (["--ref-hops", "3"], "--ref-hops 3"),
])
def test_bad_input_is_refused_with_the_fix(capsys, extra, message):
    assert main(["bench", "online", "--bundle", str(BUNDLE), *extra]) == 2
    assert message in capsys.readouterr().err


def test_missing_bundle_is_refused(capsys, tmp_path):
    assert main(["bench", "online", "--bundle", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert "no manifest.json" in err and "gaitcast demo --quick" in err
