"""experiments/finetune_gain.py: the offline (step-2) weights of a finished unit, scored as the unit
was scored. A unit whose step 3 was skipped must score the same twice; one that fine-tuned must not."""
import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("torch")
from gaitcast.evaluation import grid  # noqa: E402
from gaitcast.evaluation.experiment import run_experiment  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TINY = {"data": {"max_windows": 6}, "finetune": {"epochs": 2}, "optim": {"batch_size": 16}}


def _tool():
    spec = importlib.util.spec_from_file_location("finetune_gain", ROOT / "experiments" / "finetune_gain.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_offline_score_matches_a_skipped_step_3_and_differs_from_a_fine_tuned_one(one_recording, tmp_path,
                                                                                   capsys):
    _, path = one_recording
    exp = tmp_path / "exp"
    for min_cycles in (1, 1000):  # 1000: no calibration part holds that many, step 3 is skipped
        train = {**TINY, "finetune": {**TINY["finetune"], "min_cycles": min_cycles}}
        s = grid.make_spec(data=str(path), models=["baseline"], target_trials=[1], subjects=["S01"],
                           epochs=1, reference="baseline", train=train)
        run_experiment(s, exp, backend="serial", quiet=True, report=False)
    tool = _tool()
    rows = tool.collect(exp, {"baseline"}, None)
    assert len(rows) == 2
    skipped = [r for r in rows if r["skipped"]]
    tuned = [r for r in rows if not r["skipped"]]
    assert len(skipped) == 1 and len(tuned) == 1
    assert skipped[0]["offline"] == pytest.approx(skipped[0]["finetuned"], abs=1e-9)
    assert tuned[0]["offline"] != pytest.approx(tuned[0]["finetuned"], abs=1e-6)
    assert tool.main([str(exp), "--target", "S01"]) == 0
    out = capsys.readouterr().out
    assert "baseline - k=1: 2 units" in out and "step 3 skipped on 1" in out
    assert "(step 3 skipped)" in out
    mean_ft = (rows[0]["finetuned"] + rows[1]["finetuned"]) / 2
    assert f"all: 2 units; RMSE fine-tuned {mean_ft:.2f}," in out


def test_an_experiment_without_run_folders_says_so(tmp_path, capsys):
    (tmp_path / "exp" / "cells" / "u").mkdir(parents=True)
    (tmp_path / "exp" / "cells" / "u" / "status.json").write_text(json.dumps({"state": "done"}))
    assert _tool().main([str(tmp_path / "exp")]) == 1
    assert "no finished unit keeps model_offline.pt" in capsys.readouterr().out
