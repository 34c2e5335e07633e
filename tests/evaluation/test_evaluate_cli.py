"""`gaitcast evaluate` from the command line: a small grid end to end, the report, a re-run that
reuses every unit, and clear errors for bad input."""
import json
import subprocess
import sys

import pytest

from gaitcast.cli import main


def test_evaluate_end_to_end_and_rerun(multi_trial, tmp_path, capsys):
    _, path = multi_trial
    out = tmp_path / "exp"
    argv = ["evaluate", "--data", str(path), "--out", str(out), "--models", "ridge,mean",
            "--target-trials", "0,1", "--reference", "mean", "--backend", "serial"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "[12/12]" in err and "ETA" in err  # the progress display, one line per unit
    res = json.loads((out / "results.json").read_text())
    assert len(res["cells"]) == 4 and res["run"]["done"] == 12
    report = (out / "report.md").read_text()
    for title in ("Table II analogue", "Table III analogue", "Table V analogue", "Table VI analogue",
                  "Table VII analogue", "peaks and valleys"):
        assert title in report
    assert "| ridge |" in report and "p vs mean" in report
    for png in ("fig7_curves.png", "per_subject_rmse.png"):
        assert (out / png).stat().st_size > 5000
    assert main(argv) == 0
    assert "12 skipped (finished before), 0 run" in capsys.readouterr().out
    assert main(["evaluate", "--out", str(out), "--report-only"]) == 0
    (out / "results.json").unlink()
    assert main(argv + ["--collect"]) == 0  # rebuilt from the store, nothing run
    assert json.loads((out / "results.json").read_text())["cells"] == res["cells"]


def test_grid_file_on_the_command_line(multi_trial, tmp_path):
    _, path = multi_trial
    g = tmp_path / "grid.toml"
    g.write_text(f'[grid]\ndata = "{path}"\nprotocol = "trials"\nmodels = ["ridge"]\nsubjects = ["S01"]\n'
                 'reference = "ridge"\n')
    out = tmp_path / "exp"
    assert main(["evaluate", "--grid", str(g), "--out", str(out), "--backend", "serial", "--quiet"]) == 0
    res = json.loads((out / "results.json").read_text())
    (cell,) = res["cells"]
    assert res["protocol"]["name"] == "trials" and cell["n_done"] == 3 and list(cell["per_subject"]) == ["S01"]


@pytest.mark.parametrize("extra,msg", [
    (["--models", "rige"], "unknown model 'rige'"),
    (["--subjects", "S9"], "unknown subject"),
    (["--target-trials", "3"], "would leave none to test"),
    (["--gap", "0.2"], "shorter than one window"),
])
def test_bad_input_is_a_clear_error(multi_trial, tmp_path, capsys, extra, msg):
    _, path = multi_trial
    rc = main(["evaluate", "--data", str(path), "--out", str(tmp_path / "e"), "--backend", "serial",
               "--models", "ridge", *extra])
    assert rc == 2 and msg in capsys.readouterr().err


def test_failed_unit_gives_exit_code_1_and_names_the_error_file(multi_trial, tmp_path, helpers_on_path):
    _, path = multi_trial
    r = subprocess.run([sys.executable, "-m", "gaitcast", "evaluate", "--data", str(path), "--out",
                        str(tmp_path / "e"), "--models", "evalhelpers:ridge_failing_on_s02", "--backend",
                        "local", "--workers", "2", "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "FAILED" in r.stderr and "deliberate failure for S02" in r.stderr and "error.txt" in r.stderr
