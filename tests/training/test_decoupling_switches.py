"""The readings of decoupling (docs/model.md, "Readings of decoupling"): D detaches the amplitude
head from the encoder, U puts L1/L2 in angle units, S selects on the validation angle RMSE, and the
"run" schedule anneals to its floor at the run's last optimizer step."""
import csv
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from gaitcast.errors import ConfigError  # noqa: E402
from gaitcast.evaluation.models import normalise_variant  # noqa: E402
from gaitcast.training.loop import StepSpec, fit, run_cosine_lr  # noqa: E402
from gaitcast.training.models import Variant, build_model  # noqa: E402
from gaitcast.training.run import train_pipeline  # noqa: E402
from gaitcast.training.steps import epoch_batches, main_loss  # noqa: E402


def _l2_grads(variant):
    torch.manual_seed(0)
    model = build_model("proposed", 3, 300, variant)
    model.train()
    out = model(torch.randn(4, 3, 300))
    F.mse_loss(out["amplitude"], torch.randn(4, 2)).backward()  # L2 alone
    enc = [p.grad for p in model.encoder.parameters()]
    amp = [p.grad for p in model.amplitude_head.parameters()]
    return enc, amp


def test_detach_stops_l2_at_the_encoder():
    enc, amp = _l2_grads("A,D")
    assert all(g is None or float(g.abs().max()) == 0.0 for g in enc)
    assert all(g is not None and float(g.abs().max()) > 0 for g in amp)
    enc, _ = _l2_grads("A")                                    # without D, L2 trains the encoder
    assert any(g is not None and float(g.abs().max()) > 0 for g in enc)


class _Fixed(nn.Module):
    """Stands in for a decoupled network with chosen outputs, to price an error in the loss."""
    decouple, angle_units = True, True

    def __init__(self, pattern, amplitude, mean, std):
        super().__init__()
        self.out = {"pattern": torch.tensor(pattern), "amplitude": torch.tensor(amplitude)}
        self.register_buffer("target_mean", torch.tensor(mean))
        self.register_buffer("target_std", torch.tensor(std))

    def forward(self, x):
        return self.out


def test_angle_units_price_one_degree_alike():
    mean, std = [0.0, 20.0, 30.0], [0.5, 5.0, 4.0]       # G, mu (deg), sigma (deg)
    true = torch.tensor([[0.4, 1.0, -0.5]])              # z-scored: G 0.2, mu 25 deg, sigma 28 deg
    s_angle = 10.0
    loss = main_loss(1.0, angle_scaler=(np.array([30.0]), np.array([s_angle])))
    batch = {"x": None, "y": true}
    # 1 deg of sigma error, nothing else
    sig = _Fixed([[0.4]], [[1.0, -0.5 + 1.0 / 4.0]], mean, std)
    _, c = loss(sig, batch)
    assert c["L1_pattern"] == pytest.approx(0.0, abs=1e-12)
    assert c["L2_amplitude"] == pytest.approx(1.0 / s_angle ** 2, rel=1e-5)
    # a pattern error that moves the angle by 1 deg at the true amplitude (mu = 25 deg): dG = 1/25
    pat = _Fixed([[0.4 + (1.0 / 25.0) / 0.5]], [[1.0, -0.5]], mean, std)
    _, c = loss(pat, batch)
    assert c["L1_pattern"] == pytest.approx(1.0 / s_angle ** 2, rel=1e-5)
    assert c["L2_amplitude"] == pytest.approx(0.0, abs=1e-12)
    # 1 deg of mu error costs the same as 1 deg of sigma error
    mu = _Fixed([[0.4]], [[1.0 + 1.0 / 5.0, -0.5]], mean, std)
    assert loss(mu, batch)[1]["L2_amplitude"] == pytest.approx(1.0 / s_angle ** 2, rel=1e-5)
    # the z-scored losses (no U) price the same two errors differently (here ~5x apart)
    sig.angle_units = pat.angle_units = False
    ratio = loss(sig, batch)[1]["L2_amplitude"] / loss(pat, batch)[1]["L1_pattern"]
    assert ratio == pytest.approx((0.25 ** 2 / 2) / 0.08 ** 2, rel=1e-5)


def test_variant_letters_parse_and_need_a():
    assert Variant.parse("ADUS") == Variant(True, False, False, False, True, True, True)
    assert str(Variant.parse("A,B,C,D")) == "A,B,C,D"
    assert normalise_variant("proposed", "sudcba") == "ABCDUS"
    assert normalise_variant("proposed", "ABC") == "ABC"          # existing grids keep their hashes
    for v in ("D", "U", "BU"):
        with pytest.raises(ConfigError, match="needs A"):
            Variant.parse(v)
        with pytest.raises(ConfigError, match="needs A"):
            normalise_variant("proposed", v)


def test_run_schedule_anneals_to_its_floor_at_the_last_step():
    spec = StepSpec("t", 3, 0, 2e-3, (0.9, 0.99), 0.0, 20, 1e-8, 0, "run")
    assert run_cosine_lr(spec, 0, 30) == pytest.approx(2e-3)
    assert run_cosine_lr(spec, 29, 30) == 1e-8
    lrs = []
    model = nn.Linear(2, 1)

    def loss_fn(m, batch):
        return F.mse_loss(m(batch["x"]), batch["y"]), {}
    x, y = torch.randn(40, 2), torch.randn(40, 1)
    res = fit(model, spec, lambda rng: epoch_batches(40, 8, rng),
              lambda idx, rng=None: {"x": x[idx], "y": y[idx], "n": len(idx)}, lambda m: 0.0, loss_fn,
              progress=False)
    lrs = [h["lr"] for h in res.history]
    assert lrs[-1] == 1e-8 and lrs[0] > lrs[1] > lrs[2]
    assert res.schedule == {"kind": "cosine over the run", "lr": 2e-3, "lr_min": 1e-8, "optimizer_steps": 15}
    # the paper's warm restarts (period 20) leave a 3-epoch run far above the floor
    old = fit(nn.Linear(2, 1), StepSpec("t", 3, 0, 2e-3, (0.9, 0.99), 0.0, 20, 1e-8, 0), lambda rng:
              epoch_batches(40, 8, rng), lambda idx, rng=None: {"x": x[idx], "y": y[idx], "n": len(idx)},
              lambda m: 0.0, loss_fn, progress=False)
    assert old.history[-1]["lr"] > 1e-3


def _metrics(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("model,variant,select", [("proposed", "A,D,U,S", "loss"), ("stcnn", "none", "angle")])
def test_selection_on_the_validation_angle_rmse(model, variant, select, tiny_dataset, tiny_config, tmp_path):
    cfg = tiny_config(model={"name": model, "variant": variant}, main={"epochs": 4, "patience": 0,
                                                                       "select": select},
                      optim={"schedule": "run"})
    train = [r for r in tiny_dataset if r.subject != "S03"]
    run = train_pipeline(train, [], cfg, out=tmp_path, progress=False)
    rows = _metrics(tmp_path / "metrics" / "main.csv")
    rmse = [float(r["val_loss"]) for r in rows]                 # the selection value is the angle RMSE
    assert run.steps["main"]["best_epoch"] == int(np.argmin(rmse)) + 1
    assert "val_main_loss" in rows[0]
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["model"]["selection"] == "validation angle RMSE"
    assert meta["steps"]["main"]["schedule"]["kind"] == "cosine over the run"
    assert float(rows[-1]["lr"]) == cfg["optim"]["lr_min"]


def test_default_selection_is_the_loss_and_records_the_angle_rmse(tiny_dataset, tiny_config, tmp_path):
    cfg = tiny_config(model={"name": "proposed", "variant": "A"}, main={"epochs": 3, "patience": 0})
    run = train_pipeline([r for r in tiny_dataset if r.subject != "S03"], [], cfg, out=tmp_path, progress=False)
    rows = _metrics(tmp_path / "metrics" / "main.csv")
    assert run.steps["main"]["best_epoch"] == int(np.argmin([float(r["val_loss"]) for r in rows])) + 1
    assert all(np.isfinite(float(r["val_angle_rmse"])) for r in rows)
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["model"]["selection"] == "validation loss"
    assert meta["steps"]["main"]["schedule"]["period_epochs"] == 20


def test_bad_schedule_and_select_are_named(tiny_config):
    with pytest.raises(ConfigError, match="optim.schedule"):
        tiny_config(optim={"schedule": "linear"})
    with pytest.raises(ConfigError, match="main.select"):
        tiny_config(main={"select": "rmse"})
