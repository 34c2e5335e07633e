"""AdaBN (Li et al.): the target's batch-norm statistics are exactly those of all its calibration
windows under the adapted network, and the adapted model is no worse than predicting the mean."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.data.labels import gait_labels  # noqa: E402
from gaitcast.data.windows import window_starts, window_view  # noqa: E402
from gaitcast.training.models import build_model  # noqa: E402
from gaitcast.training.models.adabn import _rows, adapt_batchnorm, batchnorm_layers  # noqa: E402
from gaitcast.training.predict import predict  # noqa: E402
from gaitcast.training.run import split_target, train_pipeline  # noqa: E402


def bn_input_stats(model, x, batch=32):
    """Population mean/var of every BN layer's input over x, the model in eval mode."""
    bns = batchnorm_layers(model)
    rows = {id(b): [] for b in bns}
    hooks = [b.register_forward_pre_hook(lambda m, i: rows[id(m)].append(_rows(m, i[0]).double()))
             for b in bns]
    model.eval()
    with torch.no_grad():
        for i in range(0, x.shape[0], batch):
            model(x[i:i + batch])
    for h in hooks:
        h.remove()
    out = []
    for b in bns:
        r = torch.cat(rows[id(b)])
        out.append((r.mean(0), r.var(0, unbiased=False)))
    return out


def test_adapt_batchnorm_is_exact_over_unequal_batches(tiny_dataset, tiny_config):
    from gaitcast.training import pipeline as pl

    ws, _ = pl.dataset_windowset(tiny_dataset.select(subjects=["S01"]), tiny_config(), "all", 0.0, 0)
    x = torch.from_numpy(ws.gather(np.arange(len(ws)))) * 2.0 + 1.0
    torch.manual_seed(0)
    model = build_model("adabn", ws.channels, ws.length)
    parts = [x[:7], x[7:50], x[50:]]  # unequal batches: a running average of batch stats is not exact
    assert adapt_batchnorm(model, parts) == x.shape[0]
    for bn, (mean, var) in zip(batchnorm_layers(model), bn_input_stats(model, x)):
        torch.testing.assert_close(bn.running_mean.double(), mean, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(bn.running_var.double(), var, rtol=1e-4, atol=1e-5)
    assert not model.training


@pytest.fixture(scope="module")
def adabn_run(tiny_dataset, tiny_config):
    cfg = tiny_config(model={"name": "adabn"})
    tr, ca, te = split_target(tiny_dataset, "S03", cfg)
    return train_pipeline(tr, ca, cfg, progress=False), tr, ca, te[0]


def test_adabn_statistics_are_all_calibration_windows(adabn_run):
    run, _, ca, _ = adabn_run
    L, S, _ = run.spec.samples(run.fs)
    mean, std = run.stats_for("S03")
    from gaitcast import dsp

    z = dsp.preprocess(ca[0].emg, run.design, mean, std)
    starts = np.arange(0, z.shape[0] - L + 1, S)
    # every calibration window (no labels needed), not the training cap data.max_windows
    assert run.steps["finetune"]["adabn_windows"] == starts.size > run.config["data"]["max_windows"]
    x = torch.from_numpy(np.ascontiguousarray(window_view(z, L)[starts], dtype=np.float32))
    for bn, (m, v) in zip(batchnorm_layers(run.model), bn_input_stats(run.model, x)):
        torch.testing.assert_close(bn.running_mean.double(), m, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(bn.running_var.double(), v, rtol=1e-4, atol=1e-5)


def test_adabn_is_not_worse_than_the_training_mean(adabn_run):
    run, tr, ca, rec = adabn_run
    lab = gait_labels(rec)
    L, _, H = run.spec.samples(run.fs)
    starts = window_starts(rec.emg.shape[0], rec.emg_fs, run.spec, lab.valid)
    y = lab.angle[starts + L - 1 + H]
    pred = predict(run, rec, starts)["angle"]
    train_mean = np.nanmean(np.concatenate([gait_labels(r).angle for r in tr]))
    rmse = float(np.sqrt(np.mean((pred - y) ** 2)))
    assert rmse <= float(np.sqrt(np.mean((train_mean - y) ** 2))), rmse


def test_adabn_source_model_holds_the_training_windows_statistics(tiny_dataset, tiny_config):
    from gaitcast.training import pipeline as pl

    cfg = tiny_config(model={"name": "adabn"})
    ds = tiny_dataset.select(subjects=["S01", "S02"])
    run = train_pipeline(list(ds), [], cfg, progress=False)  # no target: the offline (source) model
    d = cfg["data"]
    ws, _ = pl.dataset_windowset(ds, cfg, "train", d["val_fraction"], d["max_windows"])
    assert run.steps["main"]["windows"] == len(ws)
    x = torch.from_numpy(ws.gather(np.arange(len(ws))))
    for bn, (m, v) in zip(batchnorm_layers(run.model), bn_input_stats(run.model, x)):
        torch.testing.assert_close(bn.running_mean.double(), m, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(bn.running_var.double(), v, rtol=1e-4, atol=1e-5)
