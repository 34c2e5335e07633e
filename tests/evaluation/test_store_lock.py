"""One run at a time per experiment folder, and local pool workers die with their run: a killed
`gaitcast evaluate` once left workers writing units that the restarted run was redoing (two runs
raced on one unit's checkpoint)."""
import os
import signal
import subprocess
import sys
import time

import pytest

from gaitcast.evaluation import grid
from gaitcast.evaluation.runner import run_units
from gaitcast.evaluation.store import ExperimentBusy, Store


def test_a_second_run_on_a_busy_folder_is_refused_with_the_holder(tmp_path):
    store = Store(tmp_path / "exp")
    with store.lock():
        with pytest.raises(ExperimentBusy, match=rf"in use by another run \(pid {os.getpid()}, started "):
            run_units([{"hash": "x"}], Store(tmp_path / "exp"), backend="serial")
    with store.lock():  # released: the next run goes ahead
        pass


def test_the_lock_goes_with_a_killed_holder(tmp_path):
    code = ("import sys, time; from gaitcast.evaluation.store import Store\n"
            "with Store(sys.argv[1]).lock():\n    print('held', flush=True); time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "exp")], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(ExperimentBusy):
            with Store(tmp_path / "exp").lock():
                pass
    finally:
        p.kill()
        p.wait()
    with Store(tmp_path / "exp").lock():
        pass


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_pool_workers_die_with_a_killed_run(tmp_path):
    # The run's pool, as run_units builds it; its process is then killed with SIGKILL (no cleanup).
    code = ("import multiprocessing as mp, os, sys, time\n"
            "from concurrent.futures import ProcessPoolExecutor\n"
            "from gaitcast.evaluation.runner import _init_worker\n"
            "if __name__ == '__main__':\n"
            "    pool = ProcessPoolExecutor(2, mp_context=mp.get_context('spawn'), initializer=_init_worker,\n"
            "                               initargs=(1, os.getpid()))\n"
            "    futs = [pool.submit(time.sleep, 120) for _ in range(2)]\n"
            "    while len(pool._processes) < 2: time.sleep(0.05)\n"
            "    time.sleep(2)\n"
            "    print(' '.join(str(p) for p in pool._processes), flush=True)\n"
            "    os.kill(os.getpid(), 9)\n")
    script = tmp_path / "run.py"
    script.write_text(code)
    p = subprocess.run([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, timeout=120)
    assert p.returncode == -signal.SIGKILL
    workers = [int(x) for x in p.stdout.split()]
    assert len(workers) == 2
    deadline = time.monotonic() + 60
    while not all(_gone(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    alive = [w for w in workers if not _gone(w)]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, f"pool workers {alive} outlived their run"


def test_grid_units_are_unchanged_by_the_lock(multi_trial, tmp_path):
    _, path = multi_trial
    s = grid.make_spec(data=str(path), models=["mean"], target_trials=[1], reference="mean")
    from gaitcast.evaluation.experiment import run_experiment

    _, first = run_experiment(s, tmp_path / "exp", backend="serial", quiet=True, report=False)
    _, again = run_experiment(s, tmp_path / "exp", backend="serial", quiet=True, report=False)
    assert first.done > 0 and (again.skipped, again.done) == (first.done, 0)
    assert (tmp_path / "exp" / ".lock").read_text().startswith("pid ")
