"""`run_experiment`: the whole of `gaitcast evaluate` as one call (grid -> units -> store -> results)."""
from __future__ import annotations

import json
from pathlib import Path

from gaitcast.errors import ConfigError
from gaitcast.evaluation import aggregate, grid
from gaitcast.evaluation.runner import Progress, RunSummary, run_units
from gaitcast.evaluation.provenance import versions_of
from gaitcast.evaluation.store import Store
from gaitcast.data import load_dataset
from gaitcast.evaluation.report import write_report


def run_experiment(spec: grid.GridSpec, out, backend: str = "local", workers: int | None = None,
                   scheduler: str | None = None, threads: int = 1, quiet: bool = False,
                   retry_failed: bool = True, report: bool = True, collect_only: bool = False
                   ) -> tuple[dict, RunSummary]:
    """Run the grid's unfinished units, then write results.json, results.csv and report.md from the
    whole store. `collect_only`: run nothing, only rebuild those files (e.g. while a run goes on)."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ds = load_dataset(spec.data, format=spec.format, **spec.data_options)
    fp = grid.fingerprint(ds)
    units = grid.expand(spec, ds, fp)
    if not units:
        raise ConfigError("the grid is empty: check --models, --subjects and --target-trials")
    store = Store(out)
    store.write_json("grid.json", {"spec": grid.spec_dict(spec), "units": [u["hash"] for u in units]})
    if collect_only:
        summary = RunSummary("collect", len(units))
        states = [store.state(u["hash"]) for u in units]
        summary.skipped = states.count("done")
        summary.failed = [(u, (store.status(u["hash"]) or {}).get("error")) for u, st in zip(units, states)
                          if st == "failed"]
    else:
        summary = run_units(units, store, backend, workers, scheduler, threads,
                            Progress(len(units), quiet=quiet), retry_failed)
    r0 = ds[0]
    header = {
        "dataset": {"path": str(Path(spec.data).resolve()), "format": spec.format, "fingerprint": fp,
                    "subjects": ds.subjects(), "n_recordings": len(ds), "channels": list(r0.channels),
                    "emg_fs": r0.emg_fs, "angle_fs": r0.angle_fs},
        "protocol": {"name": spec.protocol, "calib_fraction": spec.calib_fraction, "gap_s": spec.gap_s,
                     "folds": spec.folds,
                     "one_recording": all(sum(1 for r in ds if r.subject == s) == 1 for s in ds.subjects())},
        "horizon_ms": round(spec.horizon_s * 1000, 3), "window_ms": round(spec.window_s * 1000, 3),
        "stride_ms": round(spec.stride_s * 1000, 3), "reference": spec.reference,
        "grid": grid.spec_dict(spec),
        "run": {"run_id": summary.run_id, "units": summary.total, "skipped": summary.skipped,
                "done": summary.done, "failed": len(summary.failed), "resumed": summary.resumed,
                "code_versions": versions_of(store.status(u["hash"]) for u in units)},
    }
    results, rows = aggregate.build(units, store, header)
    store.write_json("results.json", results)
    aggregate.write_csv(out / "results.csv", rows)
    if report:

        write_report(out, results, store)
    return results, summary


def load_results(out) -> dict:
    p = Path(out) / "results.json"
    if not p.exists():
        raise ConfigError(f"{p} not found; run gaitcast evaluate --out {out} first")
    return json.loads(p.read_text())
