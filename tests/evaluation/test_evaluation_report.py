"""report.md tables and docs/results.md generation, from real (ridge/mean) runs and from a
results.json laid out by hand to pin the ablation and threshold tables' structure."""
import json

from gaitcast.apps import results_doc
from gaitcast.evaluation import grid, report
from gaitcast.evaluation.experiment import run_experiment


def per_subject(values):
    return {f"S{i}": {"rmse": v, "nrmse": v / 60, "r2": 1 - v / 30, "mae": 0.8 * v, "n_windows": 100,
                      "extrema": {"peak": v + 2, "valley": v + 1, "elsewhere": v - 1}, "per_speed": {"3": {
                          "rmse": v, "nrmse": v / 60, "r2": 0.5, "mae": v}}} for i, v in enumerate(values)}


def cell(model, variant, k, thr, values, source=None):
    return {"model": model, "variant": variant, "target_trials": k, "threshold": thr, "seed": 0,
            "n_folds": len(values), "n_done": len(values), "n_failed": 0, "mask_source": source,
            "per_subject": per_subject(values), "units": []}


def hand_results():
    cells = []
    for k in (0, 1):
        cells.append(cell("baseline", "-", k, "-", [10, 11, 12, 13, 14, 15]))
        cells.append(cell("proposed", "ABC", k, "mean", [8, 9, 10, 11, 12, 13],
                          "training-average" if k == 0 else "calibration"))
        cells.append(cell("proposed", "ABC", k, "q1", [9, 9, 10, 12, 12, 14]))
        cells.append(cell("proposed", "none", k, "-", [10.5, 11, 12.5, 13, 14, 15.5]))
    return {"dataset": {"path": "x", "fingerprint": "f", "subjects": [f"S{i}" for i in range(6)],
                        "n_recordings": 6, "channels": ["RF"], "emg_fs": 1000.0},
            "protocol": {"name": "loso"}, "reference": "baseline", "horizon_ms": 50, "window_ms": 1000,
            "stride_ms": 50, "grid": {"variants": ["ABC", "none"], "thresholds": ["q1", "mean"]},
            "run": {"run_id": "r", "units": 0, "skipped": 0, "done": 0, "failed": 0}, "cells": cells, "failed": []}


def test_ablation_threshold_and_models_tables():
    v = report.View(hand_results())
    assert v.ks == [0, 1] and v.k_main == 1 and v.main_variant == "ABC" and v.main_threshold == "mean"
    models = report.table_models(v, 1)
    # proposed beats the baseline on all 6 subjects by 2 deg: exact Wilcoxon p = 2/64
    assert "| proposed ABC, mean | 10.50 (1.71) |" in models and "0.0312 (−2.00; 6/6)" in models
    abl = report.table_ablation(v)
    assert "| variant | k = 0 | k = 1 |" in abl and "proposed none" in abl and "baseline (reference)" in abl
    thr = report.table_thresholds(v, 1)
    assert "| Q1 |" in thr and "| mean (the paper's Q2) |" in thr and "Q3" not in thr
    assert any("k = 0" in n and "average of the training subjects' principal masks" in n for n in report.notes(v))
    assert results_doc.losses(v) == []  # proposed ABC beats the baseline and the "none" variant


def test_losses_name_every_comparison_the_proposed_model_does_not_win():
    r = hand_results()
    r["cells"].append(cell("lstm", "-", 1, "-", [7, 8, 9, 10, 11, 12]))
    lost = results_doc.losses(report.View(r))
    assert len(lost) == 1 and lost[0].startswith("k = 1: lstm 9.50 (1.71)° vs proposed ABC, mean 10.50 (1.71)°")


def test_results_doc_from_a_real_run(multi_trial, tmp_path):
    _, path = multi_trial
    exp = tmp_path / "exp"
    run_experiment(grid.make_spec(data=str(path), models=["ridge", "mean"], target_trials=[1], reference="mean"),
                   exp, backend="serial", quiet=True)
    spec = tmp_path / "results.toml"
    (tmp_path / "f.md").write_text("Hand-written findings.")
    spec.write_text(f'title = "Results"\n[[run]]\ntitle = "Tiny"\nexp = "exp"\ncommands = ["gaitcast evaluate x"]\n'
                    f'findings = "f.md"\n')
    out = tmp_path / "docs" / "results.md"
    out.parent.mkdir()
    assert results_doc.main([str(spec), "--out", str(out)]) == 0
    text = out.read_text()
    res = json.loads((exp / "results.json").read_text())
    ridge = next(c for c in res["cells"] if c["model"] == "ridge")
    assert f"{ridge['rmse']['mean']:.2f} ({ridge['rmse']['std']:.2f})" in text  # the run's number, verbatim
    assert "gaitcast evaluate x" in text and "Hand-written findings." in text
    assert (out.parent / "results" / "run1_fig7_curves.png").exists()


def test_threshold_table_uses_the_k_where_the_thresholds_ran():
    """A grid with every model at k = 0..3 but the threshold study at k = 1 only (the synthetic run):
    the models' main k is 3, Table VI must still show the k = 1 study."""
    r = hand_results()
    r["cells"] = [c for c in r["cells"] if not (c["target_trials"] == 0 and c["threshold"] == "q1")]
    for k in (2, 3):
        r["cells"].append(cell("baseline", "-", k, "-", [10, 11, 12, 13, 14, 15]))
        r["cells"].append(cell("proposed", "ABC", k, "mean", [8, 9, 10, 11, 12, 13]))
        r["cells"].append(cell("lstm", "-", k, "-", [9, 9, 9, 9, 9, 9]))
    v = report.View(r)
    assert v.k_main == 3 and v.k_thresholds == 1
    titles = dict(report.sections(v))
    assert "Table VI analogue: activation thresholds (proposed ABC, k = 1)" in titles
    assert "| Q1 |" in titles["Table VI analogue: activation thresholds (proposed ABC, k = 1)"]
