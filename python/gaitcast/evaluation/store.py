"""The result store: one folder per unit under EXP/cells/<hash>/, written atomically.

    config.json        the unit's resolved config (its hash is the folder name)
    status.json        {"state": "running"|"done"|"failed", "attempts", "run_id", "started", "finished"}
    result.json        metrics of a finished unit (see docs/evaluation.md)
    predictions.npz    per-window truth and predictions (figures, re-scoring)
    error.txt          the traceback of the last failure
    work/              the model's run folder; its checkpoints/ (removed once the unit is done)
                       let an interrupted unit resume

A unit is finished only when status.json says "done", which is written last: a crash at any point
leaves it "running" (interrupted) or absent, and the next run does it again. One run at a time
writes a store (`Store.lock`, an flock on EXP/.lock): two would redo each other's "running" units
and race on their checkpoints.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from gaitcast.errors import GaitcastError


class ExperimentBusy(GaitcastError, RuntimeError):
    """Another run holds the experiment folder."""


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    tmp.replace(path)


def _json(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=True, default=_default, allow_nan=True) + "\n"


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


class Store:
    def __init__(self, exp_dir):
        self.root = Path(exp_dir)
        self.cells = self.root / "cells"
        self.cells.mkdir(parents=True, exist_ok=True)

    @contextlib.contextmanager
    def lock(self):
        """Hold EXP/.lock for a run; the kernel drops it when the process dies, however it dies."""
        path = self.root / ".lock"
        fh = open(path, "a+")
        try:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown"
                raise ExperimentBusy(f"experiment folder {self.root} is in use by another run ({holder}); wait "
                                     "for it to finish or stop it, then run again (two runs on one folder would "
                                     "redo each other's units). `--collect` only reads it and may run "
                                     "alongside") from None
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()}, started {time.strftime('%Y-%m-%dT%H:%M:%S')}\n")
            fh.flush()
            yield
        finally:
            fh.close()

    def done_units(self):
        """(cell folder, config) of every finished unit in the store, in folder order."""
        for d in sorted(self.cells.iterdir()):
            try:
                cfg = json.loads((d / "config.json").read_text())
            except FileNotFoundError:
                continue
            if self.state(d.name) == "done":
                yield d, cfg

    def dir(self, h: str) -> Path:
        return self.cells / h

    def work_dir(self, h: str) -> Path:
        d = self.dir(h) / "work"
        d.mkdir(parents=True, exist_ok=True)
        return d

    def status(self, h: str) -> dict | None:
        p = self.dir(h) / "status.json"
        try:
            return json.loads(p.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def state(self, h: str) -> str:
        st = self.status(h)
        return st["state"] if st else "new"

    def _set_status(self, h: str, **kv) -> dict:
        st = self.status(h) or {"attempts": 0}
        st.update(kv)
        _write_atomic(self.dir(h) / "status.json", _json(st))
        return st

    def mark_running(self, u: dict, run_id: str) -> None:
        d = self.dir(u["hash"])
        d.mkdir(parents=True, exist_ok=True)
        _write_atomic(d / "config.json", _json(u))
        st = self.status(u["hash"]) or {"attempts": 0}
        self._set_status(u["hash"], state="running", attempts=st["attempts"] + 1, run_id=run_id,
                         started=time.time(), finished=None)

    def save_done(self, u: dict, res: dict, run_id: str, code_version: str | None = None) -> None:
        d = self.dir(u["hash"])
        d.mkdir(parents=True, exist_ok=True)
        pred = res.get("predictions") or {}
        tmp = d / f"predictions.tmp{os.getpid()}.npz"
        np.savez_compressed(tmp, **pred)
        tmp.replace(d / "predictions.npz")
        meta = {k: res.get(k) for k in ("metrics", "mask_source", "state_digest", "n_train", "n_calib", "seconds", "log")}
        _write_atomic(d / "result.json", _json(meta))
        (d / "error.txt").unlink(missing_ok=True)
        self._set_status(u["hash"], state="done", finished=time.time(), finished_by=run_id,
                         code_version=code_version)
        # Checkpoints only serve resuming; a finished unit keeps its run folder (weights, config).
        shutil.rmtree(d / "work" / "checkpoints", ignore_errors=True)

    def save_failed(self, u: dict, res: dict, run_id: str) -> None:
        d = self.dir(u["hash"])
        d.mkdir(parents=True, exist_ok=True)
        _write_atomic(d / "error.txt", (res.get("error") or "") + "\n\n" + (res.get("traceback") or ""))
        self._set_status(u["hash"], state="failed", finished=time.time(), error=res.get("error"),
                         failed_by=run_id)

    def result(self, h: str) -> dict:
        return json.loads((self.dir(h) / "result.json").read_text())

    def predictions(self, h: str) -> dict:
        with np.load(self.dir(h) / "predictions.npz", allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def write_json(self, name: str, obj) -> Path:
        p = self.root / name
        _write_atomic(p, _json(obj))
        return p
