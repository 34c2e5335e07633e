"""DeepLIFT attributions (gaitcast.training.explain): summation-to-delta on trained models, the twin
equals the model, shares sum to 1, the one informative channel gets the largest share, and the
`gaitcast explain` command's outputs."""
import csv
import json
import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch")
from gaitcast.data.recording import Recording  # noqa: E402
from gaitcast.training.explain import deeplift, shares  # noqa: E402
from gaitcast.training.run import split_target, train_pipeline  # noqa: E402


def one_informative_channel(ds, keep: int, seed: int = 0):
    """Recordings whose EMG is white noise in every channel, and in channel `keep` white noise
    modulated by the knee angle 50 ms later (the prediction horizon): only that channel carries
    information on the angle."""
    from gaitcast.data.labels import angle_on_emg_timeline

    rng = np.random.default_rng(seed)
    out = []
    for r in ds:
        a = angle_on_emg_timeline(r)
        a = np.roll(np.where(np.isfinite(a), a, np.nanmean(a)), -50)
        emg = rng.standard_normal(r.emg.shape) * 0.05
        emg[:, keep] *= (a - a.min()) / (a.max() - a.min()) + 0.1
        out.append(Recording(emg, r.emg_fs, r.angle, r.angle_fs, r.channels, r.subject, r.trial, r.speed_kmh,
                             dict(r.meta)))
    return out


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_dataset, tiny_config):
    """A tiny proposed A,B,C run (timing predictor, filter, decoder), trained for real."""
    cfg = tiny_config(model={"variant": "A,B,C"})
    tr, ca, te = split_target(tiny_dataset, "S03", cfg)
    out = tmp_path_factory.mktemp("run")
    return train_pipeline(tr, ca, cfg, out=out, progress=False), out, te


def test_twin_equals_the_model_and_contributions_sum_to_the_output_difference(trained):
    run, _, te = trained
    from gaitcast.training.explain.explain import _windows, filter_weights

    x, starts, _, _ = _windows(run, te[0], 40)
    m64 = deeplift.prepare(run.model)
    w = filter_weights(run, x, te[0].subject)
    ref = np.zeros(x.shape[1:])
    for weight in (None, w):
        c, fx, fr = deeplift.attribute(m64, x, ref, weight)
        assert c.shape == x.shape
        np.testing.assert_allclose(c.sum(axis=(1, 2)), fx - fr, rtol=1e-7, atol=1e-7)
        assert np.abs(fx - fr).max() > 1e-3          # a non-trivial difference is explained
    # the twin's forward is the model's (the filtered window in, eval mode)
    with torch.no_grad():
        xin = torch.from_numpy((x * w).astype(np.float32))
        ang = run.model.denormalise(run.model(xin))["angle"].double().numpy()
    _, fx, _ = deeplift.attribute(m64, x, ref, w)
    np.testing.assert_allclose(fx, ang, rtol=1e-4, atol=1e-3)


def test_summation_to_delta_on_a_random_reference_and_the_baseline_model(tiny_dataset, tiny_config):
    """Also for the stcnn baseline (angle head, no product) and a non-zero reference."""
    cfg = tiny_config(model={"name": "stcnn"})
    tr, ca, te = split_target(tiny_dataset, "S03", cfg)
    run = train_pipeline(tr, [], cfg, progress=False)
    from gaitcast.training.explain.explain import _windows

    x, _, _, _ = _windows(run, te[0], 16)
    ref = np.random.default_rng(0).standard_normal(x.shape[1:]) * 0.3
    c, fx, fr = deeplift.attribute(deeplift.prepare(run.model), x, ref)
    np.testing.assert_allclose(c.sum(axis=(1, 2)), fx - fr, rtol=1e-7, atol=1e-7)


def test_shares_sum_to_one_and_phases_split_the_cycle(trained):
    run, _, te = trained
    from gaitcast.data.labels import gait_labels

    t = np.abs(np.random.default_rng(1).standard_normal((50, 3)))
    s = shares.shares(t)
    assert s.shape == (3,) and abs(s.sum() - 1) < 1e-12
    sel = np.zeros(50, bool)
    sel[:20] = True
    assert abs(shares.shares(t, sel).sum() - 1) < 1e-12
    assert np.isnan(shares.shares(t, np.zeros(50, bool))).all()
    lab = gait_labels(te[0])
    idx = np.arange(lab.angle.size)
    st, ok = shares.stance_mask(lab, idx), shares.in_cycle(lab, idx)
    frac = st[ok].mean()
    assert abs(frac - shares.STANCE_FRACTION) < 0.02   # 60 % of each cycle's samples are stance


def test_the_one_informative_channel_gets_the_largest_share(tiny_config):
    from gaitcast.data.synth import generate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = generate(subjects=3, speeds=(3.0,), trials=1, duration_s=14, channels=("RF", "BF", "VL"),
                      emg_fs=1000.0, angle_fs=100.0, seed=0)
    recs = one_informative_channel(list(ds), keep=1)
    cfg = tiny_config(model={"name": "stcnn"}, main={"epochs": 6}, data={"max_windows": 96})
    train = [r for r in recs if r.subject != "S03"]
    run = train_pipeline(train, [], cfg, progress=False)
    assert run.steps["main"]["best_val"] < 0.5           # it learnt the angle (normalised MSE)
    from gaitcast.training.explain.explain import _windows

    test = [r for r in recs if r.subject == "S03"][0]
    x, _, _, _ = _windows(run, test, 120)
    c, _, _ = deeplift.attribute(deeplift.prepare(run.model), x, np.zeros(x.shape[1:]))
    s = shares.shares(shares.channel_totals(c))
    assert int(np.argmax(s)) == 1 and s[1] > 0.4, s     # measured: 0.26, 0.51, 0.22


def test_gaitcast_explain_writes_figures_csv_and_markdown(trained, tiny_dataset, tmp_path):
    from gaitcast.cli import main

    _, out, _ = trained
    ds_dir = tmp_path / "ds"
    from gaitcast.data.native import save_dataset

    save_dataset(tiny_dataset, ds_dir)
    assert main(["explain", "--run", str(out), "--data", str(ds_dir), "--recording", "S03",
                 "--max-windows", "30", "--out", str(tmp_path / "ex")]) == 0
    ex = tmp_path / "ex"
    for name in ("explain.md", "explain.json", "shares.csv", "fig11_shares.png", "fig10_stance.png",
                 "fig10_swing.png"):
        assert (ex / name).is_file(), name
    rows = list(csv.DictReader(open(ex / "shares.csv")))
    for filt in ("with", "without"):
        for ph in ("stance", "swing", "all"):
            v = [float(r["share"]) for r in rows if r["filter"] == filt and r["phase"] == ph]
            assert len(v) == 3 and abs(sum(v) - 1) < 1e-9
    summ = json.loads((ex / "explain.json").read_text())
    assert summ["completeness_max_abs_error_deg"] < 1e-6
    assert summ["twin_vs_predict_max_abs_diff_deg"] < 1e-3
    assert main(["explain", "--run", str(out), "--data", str(ds_dir), "--recording", "S99",
                 "--out", str(tmp_path / "ex2")]) == 2


def test_rules_match_captum_where_captum_applies():
    """captum's DeepLift handles nn.Module nonlinearities; on modules it can see (a head of Linear +
    LeakyReLU, and conv -> nn.MaxPool1d -> LeakyReLU with a ConvPool's weights) it gives the same
    attributions as gaitcast's twin rules."""
    captum_attr = pytest.importorskip("captum.attr", reason="captum is a test dependency (requirements-dev.txt)")
    import torch.nn as nn

    from gaitcast.training.models.layers import ConvPool, mlp

    torch.manual_seed(0)
    head = mlp(40, (20, 10), 1).double().eval()
    h, h0 = torch.randn(6, 40, dtype=torch.float64), 0.3 * torch.randn(6, 40, dtype=torch.float64)
    ref = captum_attr.DeepLift(head).attribute(h, baselines=h0, target=0)
    z = torch.cat([h, h0]).requires_grad_(True)
    (g,) = torch.autograd.grad(deeplift._mlp(head, z)[:6, 0].sum(), z)
    np.testing.assert_allclose(((h - h0) * g[:6]).numpy(), ref.detach().numpy(), rtol=1e-9, atol=1e-12)

    block = ConvPool(2, 4, 5, 5, 0.2).double()

    class Plain(nn.Module):
        def __init__(self, act: bool):
            super().__init__()
            self.conv = nn.Conv1d(2, 4, 5).double()
            self.pool = nn.MaxPool1d(5)
            self.act = nn.LeakyReLU(0.2) if act else nn.Identity()
            with torch.no_grad():
                self.conv.weight.copy_(block.weight)
                self.conv.bias.copy_(block.bias)

        def forward(self, x):
            return self.act(self.pool(self.conv(x))).sum(dim=(1, 2))[:, None]

    x, x0 = torch.randn(3, 2, 64, dtype=torch.float64), 0.2 * torch.randn(3, 2, 64, dtype=torch.float64)
    z = torch.cat([x, x0]).requires_grad_(True)
    # the max-pool rule alone: conv -> nn.MaxPool1d, ours (the ConvPool twin without its LeakyReLU) = captum's
    pool_only = ConvPool(2, 4, 5, 5, None).double()
    pool_only.load_state_dict(block.state_dict())
    ref = captum_attr.DeepLift(Plain(False)).attribute(x, baselines=x0, target=0).detach().numpy()
    (g,) = torch.autograd.grad(deeplift._conv_pool(pool_only, z)[:3].sum(), z)
    np.testing.assert_allclose(((x - x0) * g[:3]).numpy(), ref, rtol=1e-6, atol=1e-9)
    # with the LeakyReLU: ours sums to the output difference; captum's does not (its rescale of the
    # activation after the pool loses part of the difference: measured 1-8 % here)
    (g,) = torch.autograd.grad(deeplift._conv_pool(block, z)[:3].sum(), z)
    with torch.no_grad():
        delta = (Plain(True)(x) - Plain(True)(x0))[:, 0].numpy()
    np.testing.assert_allclose(((x - x0) * g[:3]).numpy().sum(axis=(1, 2)), delta, rtol=1e-10)
