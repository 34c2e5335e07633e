"""The grid runner end to end with real (ridge) fits: store, skip, resume after an interruption,
failures reported without losing the rest, the local pool and Dask on loopback."""
import json

import pytest

from gaitcast.evaluation import grid
from gaitcast.evaluation.experiment import run_experiment
from gaitcast.evaluation.store import Store


def spec(path, models=("ridge", "mean"), **kw):
    return grid.make_spec(data=str(path), models=list(models), target_trials=[1], reference="mean", **kw)


def statuses(out):
    st = {}
    for d in (out / "cells").iterdir():
        s = json.loads((d / "status.json").read_text())
        cfg = json.loads((d / "config.json").read_text())
        st[(cfg["model"], cfg["fold"])] = s
    return st


def test_interrupted_grid_resumes_without_redoing_finished_units(multi_trial, tmp_path, helpers_on_path,
                                                                  monkeypatch):
    _, path = multi_trial
    out = tmp_path / "exp"
    s = spec(path, models=["evalhelpers:ridge_interrupted_on_s02"])
    monkeypatch.setenv("GAITCAST_TEST_INTERRUPT", "1")
    with pytest.raises(KeyboardInterrupt):
        run_experiment(s, out, backend="serial", quiet=True, report=False)
    first = statuses(out)
    model = "evalhelpers:ridge_interrupted_on_s02"
    assert first[(model, "S01")]["state"] == "done"
    assert first[(model, "S02")]["state"] == "running"  # interrupted mid-fit
    assert (model, "S03") not in first
    monkeypatch.delenv("GAITCAST_TEST_INTERRUPT")
    results, summary = run_experiment(s, out, backend="serial", quiet=True, report=False)
    assert (summary.skipped, summary.resumed, summary.done) == (1, 1, 2)
    second = statuses(out)
    assert second[(model, "S01")] == first[(model, "S01")]  # untouched: not redone
    assert second[(model, "S02")]["attempts"] == 2 and second[(model, "S02")]["state"] == "done"
    assert results["cells"][0]["n_done"] == 3
    # a third run has nothing to do
    _, again = run_experiment(s, out, backend="serial", quiet=True, report=False)
    assert (again.skipped, again.done) == (3, 0)


def test_failed_units_are_reported_and_the_rest_kept(multi_trial, tmp_path, helpers_on_path):
    _, path = multi_trial
    out = tmp_path / "exp"
    results, summary = run_experiment(spec(path, models=["evalhelpers:ridge_failing_on_s02", "mean"]), out,
                                      backend="serial", quiet=True, report=False)
    assert len(summary.failed) == 1 and "deliberate failure for S02" in summary.failed[0][1]
    assert summary.done == 5
    (fail,) = results["failed"]
    assert fail["fold"] == "S02" and "deliberate" in fail["error"]
    err = (out / "cells" / fail["hash"] / "error.txt").read_text()
    assert "Traceback" in err and "ridge_failing_on_s02" in err
    cell = next(c for c in results["cells"] if c["model"].startswith("evalhelpers"))
    assert cell["n_done"] == 2 and cell["n_failed"] == 1 and set(cell["per_subject"]) == {"S01", "S03"}
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 5


def test_results_json_schema_and_csv(multi_trial, tmp_path):
    _, path = multi_trial
    out = tmp_path / "exp"
    results, _ = run_experiment(spec(path), out, backend="serial", quiet=True, report=False)
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["protocol"]["name"] == "loso" and on_disk["horizon_ms"] == 50
    assert on_disk["dataset"]["subjects"] == ["S01", "S02", "S03"]
    ridge = next(c for c in on_disk["cells"] if c["model"] == "ridge")
    for key in ("model", "variant", "target_trials", "threshold", "seed", "rmse", "nrmse", "r2",
                "per_subject", "per_speed", "extrema", "paired_vs_reference"):
        assert key in ridge
    assert set(ridge["rmse"]) == {"mean", "std", "n"} and ridge["rmse"]["n"] == 3
    for subj, d in ridge["per_subject"].items():
        assert {"rmse", "nrmse", "r2", "mae", "n_windows"} <= set(d) and d["n_windows"] > 50
        assert set(d["per_speed"]) == {"3", "4"}
    assert ridge["paired_vs_reference"]["rmse"]["n"] == 3
    # the cell's mean is the mean of its subjects
    import numpy as np

    assert ridge["rmse"]["mean"] == pytest.approx(np.mean([d["rmse"] for d in ridge["per_subject"].values()]))
    store = Store(out)
    pred = store.predictions(ridge["units"][0])
    assert pred["angle_true"].shape == pred["angle_pred"].shape


def _assert_no_dashboard(cluster):
    """The scheduler's HTTP port answers its health route on loopback, but serves no dashboard."""
    import urllib.error
    import urllib.request

    port = cluster.scheduler.http_server.port if hasattr(cluster.scheduler.http_server, "port") else \
        cluster.scheduler.services["dashboard"].port
    assert urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=5).read() == b"ok"
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=5)
    assert e.value.code == 404


def test_local_pool_and_dask_give_the_serial_results(multi_trial, tmp_path):
    """The same grid through the process pool and through Dask on 127.0.0.1 (a LocalCluster with
    no dashboard, reached by its scheduler address as a lab's cluster would be)."""
    from distributed import LocalCluster

    _, path = multi_trial
    s = spec(path)
    ref, _ = run_experiment(s, tmp_path / "serial", backend="serial", quiet=True, report=False)
    pool, _ = run_experiment(s, tmp_path / "pool", backend="local", workers=2, quiet=True, report=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        _assert_no_dashboard(cluster)
        dask, summary = run_experiment(s, tmp_path / "dask", backend="dask", scheduler=cluster.scheduler_address,
                                       quiet=True, report=False)
    assert summary.done == 6
    for other in (pool, dask):
        for a, b in zip(ref["cells"], other["cells"]):
            assert (a["model"], a["target_trials"]) == (b["model"], b["target_trials"])
            for subj in a["per_subject"]:
                assert b["per_subject"][subj]["rmse"] == pytest.approx(a["per_subject"][subj]["rmse"], rel=1e-9)


def test_killed_process_is_resumed(multi_trial, tmp_path, helpers_on_path):
    """SIGKILL in the middle of a unit (no chance to clean up), then the same command again."""
    import os
    import signal
    import subprocess
    import sys
    import time

    _, path = multi_trial
    out = tmp_path / "exp"
    flag = tmp_path / "go"
    cmd = [sys.executable, "-m", "gaitcast", "evaluate", "--data", str(path), "--out", str(out), "--models",
           "evalhelpers:ridge_blocking_on_s02", "--target-trials", "1", "--backend", "serial", "--quiet"]
    env = dict(os.environ, GAITCAST_TEST_BLOCK=str(flag))
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 90
    while not (tmp_path / "go.reached").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = statuses(out)
    model = "evalhelpers:ridge_blocking_on_s02"
    assert first[(model, "S01")]["state"] == "done" and first[(model, "S02")]["state"] == "running"
    flag.write_text("go")
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "1 skipped (finished before), 2 run" in r.stdout
    second = statuses(out)
    assert second[(model, "S01")] == first[(model, "S01")]
    assert second[(model, "S02")]["attempts"] == 2 and second[(model, "S03")]["state"] == "done"
