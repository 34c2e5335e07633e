"""`gaitcast train` and `gaitcast bench train` from the command line (in-process: gaitcast.cli.main)."""
import json

import pytest

pytest.importorskip("torch")
from gaitcast.cli import main  # noqa: E402

TINY_SET = ["--set", "data.window_s=0.3", "--set", "data.max_windows=24", "--set", "optim.batch_size=16",
            "--set", "optim.threads=1", "--set", "finetune.epochs=1"]


@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory, tiny_dataset):
    from gaitcast.data.native import save_dataset

    return save_dataset(tiny_dataset, tmp_path_factory.mktemp("ds"))


def test_train_cli_runs_steps_1_to_3(tmp_path, tiny_folder, capsys):
    out = tmp_path / "run"
    rc = main(["train", "--data", str(tiny_folder), "--out", str(out), "--target", "S03", "--epochs", "1",
               "--variant", "A,B,C", "--seed", "3", "--quiet", *TINY_SET])
    assert rc == 0
    printed = capsys.readouterr().out
    # It ends with what a user wants to know: accuracy on the target's held-out part, beside the
    # mean predictor's (not the raw step dictionaries).
    assert "held-out S03" in printed and "timing:" not in printed
    import re
    rows = dict(re.findall(r"^  (model|mean predictor)\s+RMSE\s+([0-9.]+) deg", printed, re.M))
    assert set(rows) == {"model", "mean predictor"} and all(float(v) > 0 for v in rows.values())
    meta = json.loads((out / "run.json").read_text())
    assert meta["target"] == "S03" and meta["model"]["variant"] == "A,B,C"
    cfg = (out / "config.toml").read_text()
    assert "seed = 3" in cfg and "window_s = 0.3" in cfg
    # a second run into the same folder without --resume is refused
    assert main(["train", "--data", str(tiny_folder), "--out", str(out), "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err


def test_train_cli_errors_are_one_clear_line(tmp_path, tiny_folder, capsys):
    rc = main(["train", "--data", str(tiny_folder), "--out", str(tmp_path / "r"), "--set", "main.epoch=2"])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown key main.epoch" in err and "Traceback" not in err
    rc = main(["train", "--data", str(tiny_folder), "--out", str(tmp_path / "r2"), "--model", "resnet"])
    assert rc == 2 and "unknown model" in capsys.readouterr().err.lower()
    rc = main(["train", "--data", str(tiny_folder), "--out", str(tmp_path / "r3"), "--subjects", "S01",
               "--target", "S01", "--quiet"])
    assert rc == 2 and "at least one other subject" in capsys.readouterr().err


def test_train_cli_on_real_uci_data(tmp_path, shared_data):
    out = tmp_path / "uci"
    rc = main(["train", "--data", str(shared_data / "uci-lower-limb"), "--out", str(out), "--target", "11A",
               "--epochs", "1", "--quiet", "--set", "data.max_windows=12", "--set", "optim.batch_size=32",
               "--set", "finetune.epochs=1", "--set", "optim.threads=1"])
    assert rc == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["channels"] == ["RF", "BF", "VM", "ST"] and meta["fs"] == 1000.0
    assert meta["window"]["length"] == 1000


def test_bench_train_writes_the_figures(tmp_path, capsys):
    js = tmp_path / "b.json"
    rc = main(["bench", "train", "--batch", "8", "--channels", "2", "--length", "300", "--steps", "1",
               "--no-pipeline", "--profile", "--json", str(js)])
    assert rc == 0
    fig = json.loads(js.read_text())
    for k in ("samples_per_s", "efficiency", "speedup_vs_plain", "plain_samples_per_s", "matmul_gflops",
              "matmul_cpu_gflops", "cpu_efficiency"):
        assert fig[k] > 0, k
    assert fig["max_abs_output_diff_vs_plain"] < 1e-3
    from gaitcast.training.models import kernels

    assert fig["kernel_path"] == kernels.active_path() and fig["cpu"] == kernels.cpu_model()
    pr = fig["profile_ms"]  # every kernel of the model was timed, and the parts add up
    assert set(pr["by_kernel"]) == {f"{k}_{d}" for k in ("conv_pool", "batch_norm", "up_conv")
                                    for d in ("forward", "backward")}
    assert 0 < pr["kernels"] < pr["step"] and pr["forward"] + pr["backward"] + pr["adam"] <= pr["step"] + 1
    out = capsys.readouterr().out
    assert "speed-up" in out and f"on the {fig['kernel_path']} path" in out


def test_train_dry_run_prints_the_plan_train_pipeline_follows(tmp_path, tiny_folder, tiny_dataset, capsys):
    from gaitcast.training.config import load_config, parse_set
    from gaitcast.training.run import split_target, train_pipeline

    out = tmp_path / "dry"
    args = ["--target", "S03", "--epochs", "2", "--variant", "A,B,C", *TINY_SET]
    assert main(["train", "--data", str(tiny_folder), "--out", str(out), "--dry-run", *args]) == 0
    printed = capsys.readouterr().out
    plan, end = json.JSONDecoder().raw_decode(printed)
    assert not out.exists()  # nothing written
    assert "[optim]" in printed[end:] and "batch_size = 16" in printed[end:]
    assert plan["subjects"] == ["S01", "S02"] and plan["target"] == "S03" and plan["model"] == "proposed"
    assert set(plan["steps"]) == {"timing", "main", "finetune"} and plan["steps"]["main"]["epochs"] == 2
    # the numbers are the ones training then uses
    over = parse_set(TINY_SET[1::2])
    over.update(main={"epochs": 2, "patience": 0}, timing={"epochs": 2, "patience": 0}, model={"variant": "A,B,C"})
    cfg = load_config(overrides=over)
    tr, ca, _ = split_target(tiny_dataset, "S03", cfg)
    run = train_pipeline(tr, ca, cfg, progress=False)
    for k, s in plan["steps"].items():
        assert s["train_windows"] == run.steps[k]["windows"], k
        assert s["optimizer_steps_max"] == run.steps[k]["optimizer_steps_run"], k


def test_default_variant_is_the_detached_decoupling_without_a_timing_predictor(tmp_path, tiny_folder, capsys):
    """The default follows issue 20's evidence (docs/model.md, "Defaults"): proposed A,D, whose plan
    has no timing step; the paper's A,B,C is one flag away."""
    from gaitcast.training.config import load_config

    assert load_config()["model"]["variant"] == "A,D"
    args = ["--target", "S03", "--epochs", "2", *TINY_SET]
    assert main(["train", "--data", str(tiny_folder), "--out", str(tmp_path / "d"), "--dry-run", *args]) == 0
    plan, _ = json.JSONDecoder().raw_decode(capsys.readouterr().out)
    assert plan["model"] == "proposed" and set(plan["steps"]) == {"main", "finetune"}
