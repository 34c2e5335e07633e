"""Run the grid's units: skip finished ones, redo interrupted ones, keep failures from stopping the rest.

Backends:
- "local" (default): a process pool on this machine (spawned workers, one BLAS/torch thread each
  unless told otherwise), `workers` processes.
- "dask": Dask distributed. With `scheduler` ("tcp://host:8786") the units go to an existing cluster
  (e.g. one started by dask-jobqueue on Slurm, docs/evaluation.md); without it a LocalCluster on
  127.0.0.1 with no dashboard is started for the run.
- "serial": in this process (debugging, tests).
The client writes every result into the store as it arrives, so the store is the only state: kill
the run at any time and run it again (local pool workers die with it; the store's lock keeps a
second run off the folder meanwhile).
"""
from __future__ import annotations

import os
import sys
import time
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from gaitcast.errors import ConfigError
from gaitcast.evaluation import cell
from gaitcast.evaluation.store import Store
from gaitcast.evaluation.provenance import code_version
import ctypes
import multiprocessing as mp
import signal

WORKER_THREADS_ENV = "GAITCAST_WORKER_THREADS"

BACKENDS = ("local", "dask", "serial")


@dataclass
class RunSummary:
    run_id: str
    total: int
    skipped: int = 0
    done: int = 0
    failed: list = field(default_factory=list)   # (unit, error)
    resumed: int = 0                              # interrupted units found and redone

    @property
    def ok(self) -> bool:
        return not self.failed


class Progress:
    """One line per finished unit on stderr: position, what ran, its RMSE, ETA for the rest."""

    def __init__(self, total: int, stream=None, quiet: bool = False):
        self.total, self.n, self.t0 = total, 0, time.perf_counter()
        self.stream, self.quiet = stream or sys.stderr, quiet
        self.failed = 0

    def say(self, msg: str) -> None:
        if not self.quiet:
            print(msg, file=self.stream, flush=True)

    def unit(self, u: dict, res: dict) -> None:
        self.n += 1
        el = time.perf_counter() - self.t0
        eta = el / self.n * (self.total - self.n)
        what = f"{u['model']}/{u['variant']} k={u['target_trials']} thr={u['threshold']} seed={u['seed']} {u['fold']}"
        if res.get("ok"):
            m = res["metrics"]
            tail = f"RMSE {m['rmse']:.2f} deg  R2 {m['r2']:.2f}  ({res['seconds']:.1f} s)"
        else:
            self.failed += 1
            tail = f"FAILED: {res.get('error', '?')}"
        self.say(f"[{self.n:>{len(str(self.total))}}/{self.total}] {what}: {tail}  | "
                 f"{self.failed} failed, ETA {eta / 60:.1f} min")


def _init_worker(threads: int, parent: int | None = None) -> None:
    # Before torch or numpy's BLAS start their thread pools in this worker.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    if parent is not None:
        _die_with(parent)


def _die_with(parent: int) -> None:
    """SIGTERM this pool worker when the run's process dies (killed, hung up): an orphan would go on
    writing units that the next run, holding the lock, is redoing."""
    if sys.platform.startswith("linux"):

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent:  # it died before the prctl took effect
        os._exit(1)


def _run_one(u: dict, work_dir: str, threads: int) -> dict:
    _init_worker(threads)
    # Models that use threads (torch, through gaitcast.training.evaluation_models) read this bound.
    os.environ[WORKER_THREADS_ENV] = str(threads)
    return cell.execute(u, work_dir)


def run_units(units: list[dict], store: Store, backend: str = "local", workers: int | None = None,
              scheduler: str | None = None, threads: int = 1, progress: Progress | None = None,
              retry_failed: bool = True) -> RunSummary:
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; use one of {BACKENDS}")
    if scheduler and backend != "dask":
        backend = "dask"  # a scheduler address only makes sense for Dask
    with store.lock():
        return _run_locked(units, store, backend, workers, scheduler, threads, progress, retry_failed)


def _run_locked(units, store, backend, workers, scheduler, threads, progress, retry_failed) -> RunSummary:
    run_id = f"{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:6]}"
    summary = RunSummary(run_id, len(units))
    todo = []
    for u in units:
        st = store.state(u["hash"])
        if st == "done" or (st == "failed" and not retry_failed):
            summary.skipped += 1
            if st == "failed":
                summary.failed.append((u, (store.status(u["hash"]) or {}).get("error", "failed earlier")))
            continue
        if st == "running":
            summary.resumed += 1
        todo.append(u)
    progress = progress or Progress(len(todo))
    progress.total = len(todo)
    progress.say(f"evaluate: {len(units)} units, {summary.skipped} already finished, "
                 f"{summary.resumed} interrupted (redone), {len(todo)} to run on {backend}")


    version = code_version()  # the client's: remote Dask workers are expected to run the same code

    def finish(u, res):
        if res.get("ok"):
            store.save_done(u, res, run_id, version)
            summary.done += 1
        else:
            store.save_failed(u, res, run_id)
            summary.failed.append((u, res.get("error")))
        progress.unit(u, res)

    if not todo:
        return summary
    workers = max(1, int(workers or os.cpu_count() or 1))
    if backend == "serial":
        for u in todo:
            store.mark_running(u, run_id)
            finish(u, _run_one(u, str(store.work_dir(u["hash"])), threads))
    elif backend == "local":

        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                                 initializer=_init_worker, initargs=(threads, os.getpid())) as pool:
            futs = {}
            for u in todo:
                store.mark_running(u, run_id)
                futs[pool.submit(_run_one, u, str(store.work_dir(u["hash"])), threads)] = u
            for f in as_completed(futs):
                finish(futs[f], _result_of(f))
    else:
        _run_dask(todo, store, run_id, workers, scheduler, threads, finish)
    return summary


def _result_of(fut) -> dict:
    try:
        return fut.result()
    except BaseException as exc:  # the worker process died (out of memory, signal): report, go on
        return {"ok": False, "error": f"worker lost: {type(exc).__name__}: {exc}", "traceback": ""}


def _run_dask(todo, store, run_id, workers, scheduler, threads, finish) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed as d_completed  # deferred: dask.distributed (cluster extra)
    except ImportError as exc:
        raise ConfigError("the dask backend needs dask[distributed]: pip install 'gaitcast[cluster]'") from exc
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="30s")
    else:
        # Loopback only, no dashboard, one thread per worker process (the models use their own).
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, scheduler_port=0)
        client = Client(cluster)
    try:
        futs = {}
        for u in todo:
            store.mark_running(u, run_id)
            f = client.submit(_run_one, u, str(store.work_dir(u["hash"])), threads, key=f"unit-{u['hash']}-{run_id}",
                              pure=False, retries=0)
            futs[f] = u
        for f in d_completed(list(futs)):
            finish(futs[f], _result_of(f))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
