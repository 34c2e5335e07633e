"""`gaitcast bench online --view`: three sessions in one run (no viewer, the view with viewers,
no viewer again); checks the bookkeeping of the comparison, never a time threshold."""
import json
import os
import subprocess
import sys

import pytest

from view_fixtures import BUNDLE, need_runtime


def test_bench_online_view_compares_viewed_and_unviewed_sessions(tmp_path):
    need_runtime()
    js = tmp_path / "b.json"
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    p = subprocess.run([sys.executable, "-m", "gaitcast", "bench", "online", "--bundle", str(BUNDLE),
                        "--duration", "4", "--ref-hops", "20", "--view", "--json", str(js), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=240, env=env)
    assert p.returncode == 0, p.stderr
    f = json.loads(js.read_text())
    vc = f["view_cost"]
    names = [a["arm"] for a in vc["arms"]]
    assert names == ["no viewer (1)", "view + viewers", "no viewer (2)"]
    a, v, b = vc["arms"]
    assert a["total_p99_ms"] == f["session"]["e2e_p99_ms"]          # the first arm is the usual session
    for arm in vc["arms"]:
        assert arm["targets_sent"] > 20 and arm["total_p50_ms"] <= arm["total_p99_ms"] <= arm["total_max_ms"]
    assert a["viewer_updates"] is None and b["viewer_updates"] is None
    ups = v["viewer_updates"]
    assert len(ups) == 3 and sum(1 for u in ups if u.get("slow")) == 1
    assert all(u["updates"] > 10 for u in ups if not u.get("slow")), ups   # the viewers really watched
    assert vc["noise_total_p99_ms"] == pytest.approx(abs(a["total_p99_ms"] - b["total_p99_ms"]))
    assert vc["viewed_minus_unviewed_total_p99_ms"] == pytest.approx(
        v["total_p99_ms"] - (a["total_p99_ms"] + b["total_p99_ms"]) / 2)
    assert vc["within_noise"] == (abs(vc["viewed_minus_unviewed_total_p99_ms"]) <= vc["noise_total_p99_ms"])
    assert "view cost, same run" in p.stdout and "run-to-run noise" in p.stdout
    assert (tmp_path / "out" / "1-viewed" / "session" / "emg.bin").stat().st_size > 0
