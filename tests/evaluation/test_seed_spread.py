"""experiments/seed_spread.py: the per-seed and leave-one-out figures docs/results.md's findings cite."""
import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _tool():
    spec = importlib.util.spec_from_file_location("seed_spread", ROOT / "experiments" / "seed_spread.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _unit(exp, name, model, variant, seed, target, rmse, state="done", k=3):
    d = exp / "cells" / name
    d.mkdir(parents=True)
    (d / "status.json").write_text(json.dumps({"state": state}))
    (d / "config.json").write_text(json.dumps({"model": model, "variant": variant, "seed": seed, "target": target,
                                               "target_trials": k}))
    (d / "result.json").write_text(json.dumps({"metrics": {"rmse": rmse}}))


def test_per_seed_spread_and_leave_one_out(tmp_path, capsys):
    exp = tmp_path / "exp"
    base = {"S1": 10.0, "S2": 12.0, "S3": 14.0, "X": 30.0}
    for i, (s, r) in enumerate(base.items()):
        _unit(exp, f"b{i}", "baseline", "-", 0, s, r)
        _unit(exp, f"p{i}a", "proposed", "AR", 0, s, r - 1)     # 1 deg better at seed 0 ...
        _unit(exp, f"p{i}b", "proposed", "AR", 1, s, r + 3)     # ... 3 deg worse at seed 1
    _unit(exp, "unfinished", "proposed", "AR", 2, "S1", 99.0, state="running")
    _unit(exp, "other_k", "proposed", "AR", 0, "S1", 99.0, k=1)
    tool = _tool()
    assert tool.main([str(exp), "--rows", "baseline,proposed:AR", "--leave-out", "X"]) == 0
    out = capsys.readouterr().out
    assert "proposed AR: 4 subjects, seeds [0, 1]; mean 17.50, seed-to-seed std 2.00" in out
    assert "X per seed: 0: 29.0, 1: 33.0" in out
    assert "without X: mean 13.00; vs baseline: p" in out and "ahead on 0 of 3" in out
    assert tool.main([str(exp), "--rows", "proposed:AR", "--seeds", "0", "--leave-out", "X"]) == 0
    out = capsys.readouterr().out
    assert "mean 15.50, seed-to-seed std 0.00" in out and "without X: mean 11.00" in out and "ahead on 3 of 3" in out
