"""Every finished unit records the code version it ran with; results.json counts the versions and
the report warns when one table mixes several (the store's hash does not cover the code)."""
import json
import re
import subprocess
from pathlib import Path

import pytest

import gaitcast
from gaitcast.evaluation import grid, report
from gaitcast.evaluation.experiment import run_experiment
from gaitcast.evaluation.provenance import code_version, versions_of

from test_evaluation_report import hand_results


def _in_git_checkout() -> bool:
    root = Path(gaitcast.__file__).resolve().parents[2]
    r = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True)
    return r.returncode == 0


def test_code_version_names_the_commit_in_a_checkout():
    v = code_version()
    if _in_git_checkout():
        assert re.fullmatch(re.escape(gaitcast.__version__) + r"\+g[0-9a-f]{12}(\.dirty)?", v), v
    else:
        assert v == gaitcast.__version__


def test_finished_units_record_it_and_results_count_it(multi_trial, tmp_path):
    _, path = multi_trial
    s = grid.make_spec(data=str(path), models=["mean", "ridge"], target_trials=[1], reference="mean")
    results, summary = run_experiment(s, tmp_path / "exp", backend="serial", quiet=True, report=False)
    n = summary.done
    assert n > 0
    statuses = [json.loads(p.read_text()) for p in (tmp_path / "exp" / "cells").glob("*/status.json")]
    assert {st["code_version"] for st in statuses} == {code_version()}
    assert results["run"]["code_versions"] == {code_version(): n}


def test_versions_of_counts_done_units_and_unrecorded_ones():
    sts = [{"state": "done", "code_version": "0.1.0+gaaa"}, {"state": "done"}, {"state": "running"},
           None, {"state": "done", "code_version": "0.1.0+gaaa"}]
    assert versions_of(sts) == {"0.1.0+gaaa": 2, "unrecorded": 1}


@pytest.mark.parametrize("versions,warned", [({"0.1.0+gaaa": 48}, False), ({"unrecorded": 48}, False),
                                             ({"0.1.0+gaaa": 40, "0.1.0+gbbb": 8}, True),
                                             ({"0.1.0+gaaa": 40, "0.1.0+gbbb": 8, "unrecorded": 2}, True)])
def test_the_report_warns_when_units_come_from_several_versions(versions, warned):
    r = hand_results()
    r["run"]["code_versions"] = versions
    text = "\n".join(report.notes(report.View(r)))
    assert ("more than one code version (0.1.0+gaaa: 40, 0.1.0+gbbb: 8" in text) == warned
    assert "finished before gaitcast recorded code versions" not in text


def test_the_report_says_which_units_predate_version_recording():
    r = hand_results()
    r["run"]["code_versions"] = {"0.1.0+gaaa": 60, "unrecorded": 250}
    text = "\n".join(report.notes(report.View(r)))
    assert "250 unit(s) finished before gaitcast recorded code versions; the other 60 ran with 0.1.0+gaaa." in text
    assert "more than one code version" not in text
