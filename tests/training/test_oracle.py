"""Table VIII's oracle variants (gaitcast.training.oracle): true-timing phases, both ways of using the
mask, the grid's names, and the MEMD cache."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")
from gaitcast.errors import ConfigError  # noqa: E402
from gaitcast.evaluation.models import normalise_variant, resolve  # noqa: E402
from gaitcast.training import oracle  # noqa: E402
from gaitcast.training.run import split_target  # noqa: E402


def test_true_phases_follow_the_labels_and_extrapolate_outside_cycles(tiny_dataset):
    from gaitcast.data.labels import gait_labels

    lab = gait_labels(tiny_dataset[0])
    idx = np.arange(lab.phase.size)
    ph = oracle.true_phases(lab, idx)
    ok = np.isfinite(lab.phase)
    assert np.array_equal(ph[ok], lab.phase[ok])
    assert np.isfinite(ph).all() and ph.min() >= 0 and ph.max() < 1
    s, e = lab.cycles[0]
    before = np.arange(max(0, s - 50), s)
    np.testing.assert_allclose(ph[before], ((before - s) / (e - s)) % 1.0)


@pytest.mark.parametrize("variant", ["DT_I", "DT_W", "MEMD_W"])
def test_oracle_variants_train_and_predict(tiny_dataset, tiny_config, tmp_path, variant):
    cfg = tiny_config(model={"variant": "A"})
    tr, ca, te = split_target(tiny_dataset, "S03", cfg)
    run = oracle.train_oracle(tr, ca, cfg, variant, cache=tmp_path / "memd")
    C = len(tiny_dataset[0].channels)
    assert run.model.encoder.channels == (2 * C if variant.endswith("_I") else C)
    from gaitcast.data.windows import window_starts

    starts = window_starts(te[0].emg.shape[0], run.fs, run.spec)[:40]
    p = run.predict(te[0], starts)
    assert p["angle"].shape == (40,) and np.isfinite(p["angle"]).all()
    assert {"main", "finetune"} <= set(run.steps)
    assert run.mask.shape[1] == C and run.mask.min() >= 0 and run.mask.max() <= 1
    if variant.startswith("MEMD"):
        assert len(list((tmp_path / "memd").glob("*.npy"))) == len(tr) + len(ca)


def test_the_w_input_is_the_runtime_filter_and_i_stacks_the_slice():
    from gaitcast.data.masks import activation_filter

    x = torch.randn(2, 3, 50)
    sl = torch.rand(2, 3, 50)
    np.testing.assert_allclose(oracle.combine(x, sl, "W").numpy(), activation_filter(x.numpy(), sl.numpy()),
                               rtol=1e-6)
    assert torch.equal(oracle.combine(x, sl, "I"), torch.cat([x, sl], 1))


def test_grid_names():
    assert normalise_variant("oracle", "memd_w") == "MEMD_W"
    with pytest.raises(ConfigError, match="DT_I"):
        normalise_variant("oracle", "ABC")
    assert callable(resolve("oracle"))
    with pytest.raises(ConfigError, match="oracle variant"):
        oracle.parse_variant("DT_X")


def test_a_grid_with_the_oracle_reports_table_viii_and_results_doc_regenerates_its_part(tiny_dataset, tmp_path):
    """The grid runs the oracle variants as units; report.md gets the Table VIII analogue with the paper's
    figures; results_doc --part replaces only its marked block."""
    from gaitcast.apps import results_doc
    from gaitcast.data import save_dataset
    from gaitcast.evaluation import grid
    from gaitcast.evaluation.experiment import run_experiment

    data = tmp_path / "data"
    save_dataset(tiny_dataset, data)
    spec = grid.make_spec(data=str(data), models=["mean", "oracle"], variants=["DT_W", "MEMD_I"],
                          target_trials=[0], epochs=1, window_s=0.3, reference="mean",
                          train={"data": {"max_windows": 24}, "optim": {"batch_size": 32},
                                 "finetune": {"epochs": 1}})
    res, summary = run_experiment(spec, tmp_path / "exp", backend="serial", quiet=True)
    assert not summary.failed, summary.failed
    cells = {(c["model"], c["variant"]) for c in res["cells"]}
    assert {("oracle", "DT_W"), ("oracle", "MEMD_I"), ("mean", "-")} <= cells
    assert list((tmp_path / "exp" / "cache" / "memd").glob("*.npy"))
    report = (tmp_path / "exp" / "report.md").read_text()
    assert "Table VIII analogue" in report and "2.79" in report and "oracle MEMD_I" in report
    doc = tmp_path / "results.md"
    doc.write_text("# kept\n\n<!-- part:t8 -->\nold\n<!-- /part:t8 -->\ntail kept\n")
    toml = tmp_path / "r.toml"
    toml.write_text(f'[[run]]\npart = "t8"\ntitle = "T8"\nexp = "{tmp_path / "exp"}"\nsections = ["Table VIII"]\n'
                    f'[[run]]\ntitle = "other"\nexp = "{tmp_path / "missing"}"\n')
    assert results_doc.main([str(toml), "--out", str(doc), "--part", "t8"]) == 0
    text = doc.read_text()
    assert text.startswith("# kept") and text.rstrip().endswith("tail kept") and "old" not in text
    assert "## T8" in text and "Table VIII analogue" in text and "Table II analogue" not in text
