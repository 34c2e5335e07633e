"""Each variant and baseline trains for a few steps on a small synthetic set and its loss goes down."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.training import pipeline as pl  # noqa: E402
from gaitcast.training.loop import StepSpec, fit  # noqa: E402
from gaitcast.training.models import build_model  # noqa: E402
from gaitcast.training.steps import Batcher, epoch_batches, main_loss  # noqa: E402

VARIANTS = ["none", "A", "B", "C", "A,B", "A,C", "B,C", "A,B,C"]
BASELINES = ["stcnn", "lstm", "tcn", "transformer", "timesnet", "adabn", "envelope"]


@pytest.fixture(scope="module")
def windows(tiny_dataset, tiny_config):
    cfg = tiny_config(data={"max_windows": 16})
    ds = tiny_dataset.select(subjects=["S01", "S02"])
    ws, masks_t = pl.dataset_windowset(ds, cfg, "all", 0.0, 16)
    return ws, masks_t


def train_losses(model, ws, masks_t, epochs=8):
    dec = bool(getattr(model, "decouple", False))
    t = ws.targets(dec)
    scaler = (t.mean(0), t.std(0) + 1e-6)
    b = Batcher(ws, masks_t, dec, scaler, bool(getattr(model, "activation_filter", False)),
                bool(getattr(model, "predict_activation", False)), perturb=0.0)
    spec = StepSpec("t", epochs, 0, 2e-3, (0.9, 0.99), 0.0, 20, 1e-8, 0)
    loss = main_loss(1.0)
    res = fit(model, spec, lambda rng: epoch_batches(len(ws), 16, rng), b, lambda m: 0.0, loss, progress=False)
    return [h["train_loss"] for h in res.history]


@pytest.mark.parametrize("variant", VARIANTS)
def test_proposed_variant_loss_goes_down(variant, windows):
    ws, masks_t = windows
    torch.manual_seed(0)
    model = build_model("proposed", ws.channels, ws.length, variant)
    losses = train_losses(model, ws, masks_t)
    assert np.isfinite(losses).all()
    assert min(losses[-2:]) < 0.7 * losses[0], losses


@pytest.mark.parametrize("name", BASELINES)
def test_baseline_loss_goes_down(name, windows):
    ws, masks_t = windows
    torch.manual_seed(0)
    model = build_model(name, ws.channels, ws.length)
    losses = train_losses(model, ws, masks_t, epochs=10)
    assert np.isfinite(losses).all()
    assert min(losses[-2:]) < 0.85 * losses[0], losses


def test_adabn_reestimates_batchnorm_statistics(windows):
    from gaitcast.training.models.adabn import adapt_batchnorm

    ws, _ = windows
    model = build_model("adabn", ws.channels, ws.length)
    x = torch.from_numpy(ws.gather(np.arange(len(ws)))) * 3.0 + 2.0
    half = len(ws) // 2  # PyTorch averages batch means with equal weight: equal batches
    seen = adapt_batchnorm(model, [x[:half], x[half:2 * half]])
    assert seen == 2 * half
    x = x[:2 * half]
    # bn1's running mean is now the mean of its input over the whole set
    feats = []
    h = model.encoder.bn1.register_forward_hook(lambda m, i, o: feats.append(i[0].reshape(-1, 16)))
    model.eval()
    with torch.no_grad():
        model(x)
    h.remove()
    torch.testing.assert_close(model.encoder.bn1.running_mean, feats[0].mean(0), rtol=1e-4, atol=1e-4)
    assert not model.training


def test_angle_loss_is_the_reconstructed_angle_error(windows):
    """L4 = MSE of mu*G + sigma against the true angle, z-scored with the training angle's stats."""
    ws, masks_t = windows
    torch.manual_seed(0)
    model = build_model("proposed", ws.channels, ws.length, "A")
    t = ws.targets(True).astype(np.float64)
    scaler = (t.mean(0), t.std(0) + 1e-6)
    with torch.no_grad():
        model.target_mean.copy_(torch.from_numpy(scaler[0]))
        model.target_std.copy_(torch.from_numpy(scaler[1]))
    model.eval()
    b = Batcher(ws, masks_t, True, scaler)
    batch = b(np.arange(len(ws)))
    am, asd = float(ws.angle.mean()), float(ws.angle.std())
    _, comps = main_loss(1.0, 0.5, (np.array([am]), np.array([asd])))(model, batch)
    with torch.no_grad():
        pred = model.denormalise(model(batch["x"]))["angle"].double().numpy()
    true = ws.mu * ws.pattern + ws.sigma               # the labels' own decomposition
    np.testing.assert_allclose(true, ws.angle, atol=1e-3)
    expect = np.mean(((pred - am) / asd - (ws.angle - am) / asd) ** 2)
    assert comps["L4_angle"] == pytest.approx(expect, rel=1e-4)
    assert "L4_angle" not in main_loss(1.0)(model, batch)[1]     # default: the paper's loss
    with pytest.raises(ValueError, match="angle_weight"):
        main_loss(1.0, 0.5)


def test_switch_r_turns_on_the_angle_loss_and_needs_decoupling():
    from gaitcast.errors import ConfigError
    from gaitcast.evaluation.models import normalise_variant
    from gaitcast.training.models import Variant

    assert Variant.parse("A,B,C,R") == Variant(True, True, True, True)
    assert str(Variant.parse("rca")) == "A,C,R"
    assert Variant.parse("A,B,C").R is False                      # the paper's model by default
    assert build_model("proposed", 4, 1000, "A,R").angle_loss is True
    assert build_model("proposed", 4, 1000, "A,B,C").angle_loss is False
    assert normalise_variant("proposed", "rab") == "ABR"
    for bad in ("BR", "R"):
        with pytest.raises(ConfigError, match="needs A"):
            Variant.parse(bad)
        with pytest.raises(ConfigError, match="needs A"):
            normalise_variant("proposed", bad)
