"""The README's main command end to end, as a newcomer runs it: `gaitcast demo --quick` generates the
data, trains, exports, streams the held-out subject through the C++ loop to the simulator over a
pty, and writes the report, its figures and summary.json; `gaitcast report` redraws them from the
session log alone."""
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")

KEYS = ("rmse_proposed", "rmse_baseline", "e2e_p50_ms", "e2e_p99_ms", "lead_time_ms", "missed_deadlines",
        "targets_sent", "telemetry_received")


def _cli(*args, timeout=600):
    env = {**os.environ, "ORT_DISABLE_TELEMETRY": "1"}
    return subprocess.run([sys.executable, "-m", "gaitcast", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def _figures_exist(report: Path):
    figs = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", report.read_text())
    assert figs, "report.md shows no figure"
    for f in figs:
        assert (report.parent / f).stat().st_size > 1000, f


def test_quick_demo_writes_report_summary_bundle_and_logs(tmp_path):
    out = tmp_path / "demo"
    r = _cli("demo", "--quick", "--out", str(out))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    for k in KEYS:
        assert k in s, k
    for k in ("rmse_proposed", "rmse_baseline"):
        assert math.isfinite(s[k]) and 0 < s[k] < 90, (k, s[k])
    # issue 14's first impression: the quick demo tracks the held-out subject (README: R2 0.92 here),
    # offline and streamed through the loop; 0.8 leaves room for another CPU's float rounding
    for k in ("r2_proposed", "r2_online"):
        assert s[k] >= 0.8, (k, s[k])
    # every written target (sent, or held by the fault policy) is answered at most once
    assert s["targets_sent"] > 100 and 0 < s["telemetry_received"] <= s["targets_sent"] + s["targets_held"]
    assert isinstance(s["missed_deadlines"], int) and s["missed_deadlines"] >= 0
    assert 0 < s["e2e_p50_ms"] <= s["e2e_p99_ms"] <= s["e2e_max_ms"]
    assert s["lead_time_ms"] == pytest.approx(s["horizon_ms"] - s["e2e_p50_ms"], abs=1e-3)
    # the printed summary is the file's
    assert f"targets sent {s['targets_sent']}, telemetry received {s['telemetry_received']}" in r.stdout
    _figures_exist(out / "report.md")
    assert (out / "bundle" / "manifest.json").is_file() and (out / "session" / "session.csv").is_file()
    # the bundle's precision was measured here (--quantize auto, the default) and recorded
    pc = json.loads((out / "bundle" / "manifest.json").read_text())["precision_choice"]
    assert s["quantize"] == f"auto: {pc['chosen']}" and pc["candidates"][pc["chosen"]]["within_budget"]

    again = tmp_path / "redrawn"
    r2 = _cli("report", str(out / "session"), "--out", str(again), timeout=300)
    assert r2.returncode == 0, r2.stderr[-3000:]
    s2 = json.loads((again / "summary.json").read_text())
    for k in ("e2e_p50_ms", "e2e_p99_ms", "missed_deadlines", "targets_sent", "telemetry_received"):
        assert s2[k] == s[k], k
    _figures_exist(again / "report.md")
