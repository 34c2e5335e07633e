"""The three training steps (paper Section II-C) and the losses (eqs. 5-9).

Step 1, timing predictor: MSE between predicted and true (cos, sin) of the window's start and end
phase (eq. 5, on the circle). Step 2, main model: L = L1 + L2 + alpha * L3 with L1 the pattern MSE,
L2 the amplitude (mu, sigma) MSE and L3 the activation-prediction MSE (eqs. 6-9; without A, L1 is
the angle MSE and there is no L2; without B, no L3); switch R adds angle_weight * L4, the
reconstructed angle's MSE (gaitcast's, not the paper's). Training mask slices are cut at the true phases
plus a uniform random perturbation (the paper's targeted augmentation); validation slices come from
the trained timing predictor, never from labels. Step 3: fine-tuning on the target's calibration
windows (lr 5e-4, 10 epochs), or for AdaBN, batch-norm statistics re-estimated on them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from gaitcast.training.loop import StepSpec, fit
from gaitcast.training.masking import activation_filter, mask_slices
from gaitcast.training.models.timing import TimingPredictor, phases_to_circle
from gaitcast.training.models.adabn import adapt_batchnorm
from gaitcast.training.pipeline import thin, windowset_batches

EVAL_BATCH = 256
SOURCE_BN_WINDOWS = 8192  # AdaBN's source statistics: 8192 windows x C x T rows per BN feature


def step_spec(cfg: dict, step: str) -> StepSpec:
    o = cfg["optim"]
    s = cfg[step]
    lr = s.get("lr", o["lr"])
    return StepSpec(step, int(s["epochs"]), int(s["patience"]), float(lr), tuple(o["betas"]),
                    float(o["weight_decay"]), int(o["cosine_period"]), float(o["lr_min"]),
                    int(o["seed"]) + {"timing": 0, "main": 1, "finetune": 2}[step], str(o["schedule"]))


def epoch_batches(n: int, batch_size: int, rng, shuffle: bool = True):
    """Index batches of one epoch; a last batch of 1 is merged (batch norm needs 2)."""
    idx = rng.permutation(n) if shuffle else np.arange(n)
    out = [idx[i:i + batch_size] for i in range(0, n, batch_size)]
    if len(out) > 1 and out[-1].size < 2:
        out[-2] = np.concatenate([out[-2], out.pop()])
    return out


class Batcher:
    """Turns flat window indices of a WindowSet into model inputs and targets (torch tensors)."""
    def __init__(self, ws, masks_t=None, decouple=True, scaler=None, use_filter=False, predict_mask=False,
                 perturb: float = 0.0, phases=None, angle_only: bool = False):
        self.ws, self.masks_t, self.decouple = ws, masks_t, decouple
        self.use_filter, self.predict_mask, self.perturb = use_filter, predict_mask, perturb
        self.phases = phases          # (N, 2) timing-predictor phases for the filter (validation/test)
        if angle_only:  # no cycles: the target is the angle (scaler = its (mean, std)), no mask target
            self.decouple, self.predict_mask = False, False
        t = ws.targets(self.decouple)
        if scaler is not None:
            t = (t - scaler[0]) / scaler[1]
        self.targets = torch.from_numpy(t.astype(np.float32))
        self._buf = None

    def __call__(self, idx, rng=None) -> dict:
        idx = np.asarray(idx)
        ws = self.ws
        if self._buf is None or self._buf.shape[0] < idx.size:
            self._buf = np.empty((idx.size, ws.channels, ws.length), np.float32)
        x = torch.from_numpy(ws.gather(idx, self._buf[: idx.size]))
        batch = {"x": x, "y": self.targets[idx], "n": idx.size}
        if self.use_filter or self.predict_mask:
            subj = ws.subject[idx]
            ps, pe = ws.phase_start[idx], ws.phase_end[idx]
            true = mask_slices(self.masks_t, subj, ps, pe, ws.length) if self.predict_mask else None
            if self.use_filter:
                if self.phases is not None:
                    fps, fpe = self.phases[idx, 0], self.phases[idx, 1]
                elif self.perturb > 0 and rng is not None:
                    fps = ps + rng.uniform(-self.perturb, self.perturb, idx.size)
                    fpe = pe + rng.uniform(-self.perturb, self.perturb, idx.size)
                else:
                    fps, fpe = ps, pe
                sl = true if (true is not None and fps is ps) else mask_slices(self.masks_t, subj, fps, fpe,
                                                                               ws.length)
                batch["x"] = activation_filter(x, sl)
            if true is not None:
                batch["mask"] = true
        return batch


def _mean_std(scaler) -> tuple[float, float]:
    """A one-target scaler (mean, std), arrays or numbers, as two floats."""
    return tuple(float(np.asarray(v).reshape(-1)[0]) for v in scaler)


def main_loss(alpha: float, angle_weight: float = 0.0, angle_scaler=None):
    """L1 + L2 + alpha * L3, plus `angle_weight` * L4 for decoupled models: L4 is the MSE of the
    reconstructed angle mu*G + sigma against the true one (both z-scored with the training angle's
    `angle_scaler` = (mean, std)). L1 and L2 weigh an error in G alike at every phase, but the angle
    pays it times mu; L4 weighs it as the evaluation does (gaitcast's addition, not the paper's).

    Models with `angle_units` (switch U) get L1 and L2 in angle units instead of z-scored G, mu and
    sigma: L1 = mean((mu_true * dG)^2) / s^2, the angle error the pattern error makes at the true
    amplitude, and L2 = mean(dmu^2 + dsigma^2) / s^2, errors in degrees, s the training angle's std;
    so 1 deg of sigma error costs exactly what 1 deg of angle error costs a non-decoupled model
    (z-scored G, mu, sigma put the cost of 1 deg of sigma about 100x above 1 deg through G)."""
    beta = float(angle_weight)
    if beta > 0 and angle_scaler is None:
        raise ValueError("main_loss: angle_weight > 0 needs the training angle's (mean, std)")
    am, asd = _mean_std(angle_scaler) if angle_scaler is not None else (0.0, 1.0)

    def loss_fn(model, batch):
        out = model(batch["x"])
        y = batch["y"]
        comps = {}
        if getattr(model, "decouple", False):
            if getattr(model, "angle_units", False):
                if angle_scaler is None:
                    raise ValueError("main_loss: switch U (angle units) needs the training angle's (mean, std)")
                m, s = model.target_mean, model.target_std
                yt = y * s + m                                       # true G, mu, sigma
                pt = torch.cat([out["pattern"], out["amplitude"]], 1) * s + m
                l1 = torch.mean((yt[:, 1] * (pt[:, 0] - yt[:, 0])) ** 2) / asd ** 2
                l2 = torch.mean((pt[:, 1] - yt[:, 1]) ** 2 + (pt[:, 2] - yt[:, 2]) ** 2) / asd ** 2
            else:
                l1 = F.mse_loss(out["pattern"], y[:, :1])
                l2 = F.mse_loss(out["amplitude"], y[:, 1:3])
            loss = l1 + l2
            comps.update(L1_pattern=l1.item(), L2_amplitude=l2.item())
            if beta > 0:
                m, s = model.target_mean, model.target_std
                yt = y * s + m                                   # true G, mu, sigma
                true = yt[:, 1] * yt[:, 0] + yt[:, 2]
                pred = model.denormalise(out)["angle"]
                l4 = F.mse_loss((pred - am) / asd, (true - am) / asd)
                loss = loss + beta * l4
                comps["L4_angle"] = l4.item()
        else:
            l1 = F.mse_loss(out["angle"], y)
            loss = l1
            comps["L1_angle"] = l1.item()
        if "mask" in out and "mask" in batch:
            l3 = F.mse_loss(out["mask"], batch["mask"])
            loss = loss + alpha * l3
            comps["L3_activation"] = l3.item()
        return loss, comps
    return loss_fn


def angle_only_loss(angle_scaler):
    """Step 3 on windows without a complete gait cycle: MSE of the reconstructed angle (mu*G + sigma
    for decoupled models) against the true angle, both z-scored with the training angle's (mean,
    std). G, mu, sigma and the mask slice are undefined there, so L2 and L3 are not used."""
    m, s = _mean_std(angle_scaler)

    def loss_fn(model, batch):
        out = model(batch["x"])
        if getattr(model, "decouple", False):
            pred = (model.denormalise(out)["angle"][:, None] - m) / s
        else:
            pred = out["angle"]
        loss = F.mse_loss(pred, batch["y"])
        return loss, {"L_angle": loss.item()}
    return loss_fn


def timing_loss(model, batch):
    loss = F.mse_loss(model(batch["x"]), batch["y"])
    return loss, {}


def angle_rmse(model, batcher, angles: np.ndarray) -> float:
    """Validation RMSE (deg) of the model's angle (mu*G + sigma when decoupled) against `angles`
    (N,), the true angle of each of the batcher's N windows (already filtered as at test time)."""
    n = angles.size
    if n == 0:
        return float("nan")
    sq = 0.0
    for idx in epoch_batches(n, EVAL_BATCH, None, shuffle=False):
        pred = model.denormalise(model(batcher(idx)["x"]))["angle"].double().numpy()
        sq += float(np.sum((pred - angles[idx]) ** 2))
    return float(np.sqrt(sq / n))


def selects_on_angle(model, cfg) -> bool:
    """Step 2-3 selection on the validation angle RMSE: switch S, or main.select = "angle" (any model)."""
    return bool(getattr(model, "select_angle", False)) or cfg["main"]["select"] == "angle"


def mean_loss(model, loss_fn, batcher, n: int) -> float:
    if n == 0:
        return float("nan")
    tot = 0.0
    for idx in epoch_batches(n, EVAL_BATCH, None, shuffle=False):
        loss, _ = loss_fn(model, batcher(idx))
        tot += loss.item() * idx.size
    return tot / n


class _TimingBatcher:
    def __init__(self, ws):
        self.ws = ws
        self.targets = phases_to_circle(torch.from_numpy(ws.phase_start), torch.from_numpy(ws.phase_end)).float()

    def __call__(self, idx, rng=None):
        idx = np.asarray(idx)
        return {"x": torch.from_numpy(self.ws.gather(idx)), "y": self.targets[idx], "n": idx.size}


def train_timing(train_ws, val_ws, cfg, out: Path | None, resume: bool, progress: bool, log=None):
    """Step 1. Returns the trained TimingPredictor and its StepResult."""
    torch.manual_seed(int(cfg["optim"]["seed"]))
    model = TimingPredictor(train_ws.channels, train_ws.length)
    tb, vb = _TimingBatcher(train_ws), _TimingBatcher(val_ws)
    bs = int(cfg["optim"]["batch_size"])
    res = fit(model, step_spec(cfg, "timing"),
              lambda rng: epoch_batches(len(train_ws), bs, rng), tb,
              lambda m: mean_loss(m, timing_loss, vb, len(val_ws)) if len(val_ws) else
              mean_loss(m, timing_loss, tb, min(len(train_ws), 1024)),
              timing_loss, checkpoint=_ck(out, "timing"), metrics_csv=_csv(out, "timing"),
              resume=resume, progress=progress, log=log, tensorboard_dir=_tb(out))
    return model, res


@torch.no_grad()
def predict_phases(timing, ws) -> np.ndarray:
    """(N, 2) timing-predictor phases of every window of `ws`."""
    timing.eval()
    out = np.empty((len(ws), 2), np.float64)
    for idx in epoch_batches(len(ws), EVAL_BATCH, None, shuffle=False):
        out[idx] = timing.phases(torch.from_numpy(ws.gather(idx))).double().numpy()
    return out


def train_main(model, train_ws, val_ws, masks_t, scaler, cfg, timing, out: Path | None, resume: bool,
               progress: bool, step: str = "main", log=None, source_bn: bool = False,
               angle_only=None, angle_scaler=None):
    """Step 2 (step='main') or step 3 (step='finetune') for `model` in place. `source_bn`: before
    every validation, set the batch-norm statistics to the exact statistics of the training windows
    (at most SOURCE_BN_WINDOWS of them, evenly spaced; AdaBN's source model, see models/adabn.py),
    so validation, selection and the saved model all use them. `angle_only` = the training angle's (mean, std): train on the angle alone, for windows
    without a complete gait cycle (`angle_only_loss`; filter slices at the timing predictor's phases)."""
    use_filter = bool(getattr(model, "activation_filter", False))
    predict_mask = bool(getattr(model, "predict_activation", False))
    decouple = bool(getattr(model, "decouple", False))
    perturb = float(cfg["main"]["phase_perturbation"])
    ao = angle_only is not None
    if ao and decouple:
        scaler = angle_only
    tr_phases = predict_phases(timing, train_ws) if (ao and use_filter and timing is not None) else None
    tb = Batcher(train_ws, masks_t, decouple, scaler, use_filter, predict_mask, perturb, tr_phases, ao)
    val_phases = predict_phases(timing, val_ws) if (use_filter and timing is not None and len(val_ws)) else None
    vb = Batcher(val_ws, masks_t, decouple, scaler, use_filter, predict_mask, 0.0, val_phases, ao)
    loss_fn = (angle_only_loss(angle_only if decouple else scaler) if ao else
               main_loss(float(cfg["main"]["alpha"]),
                         float(cfg["main"]["angle_weight"]) if getattr(model, "angle_loss", False) else 0.0,
                         angle_scaler))
    bs = int(cfg["optim"]["batch_size"])
    if len(val_ws):
        vbatch, vn, vangle = vb, len(val_ws), val_ws.angle
    else:  # calibration too short to hold out windows: select on the training windows
        vbatch, vn = tb, min(len(train_ws), 1024)
        vangle = train_ws.angle[:vn]
    by_angle = selects_on_angle(model, cfg)

    def val(m):  # (selection value, extra columns): the loss and the angle RMSE are both recorded
        loss, rmse = mean_loss(m, loss_fn, vbatch, vn), angle_rmse(m, vbatch, np.asarray(vangle, np.float64))
        return (rmse, {"val_main_loss": loss}) if by_angle else (loss, {"val_angle_rmse": rmse})
    if source_bn:

        # an evenly spaced SOURCE_BN_WINDOWS of them bound the cost on large sets (rows = B*C*T each)
        src_ws = train_ws.subset(thin(np.arange(len(train_ws)), SOURCE_BN_WINDOWS))
        plain_val, src = val, windowset_batches(src_ws, EVAL_BATCH)

        def val(m):
            adapt_batchnorm(m, src)
            return plain_val(m)
    return fit(model, step_spec(cfg, step),
               lambda rng: epoch_batches(len(train_ws), bs, rng), tb,
               val, loss_fn, checkpoint=_ck(out, step), metrics_csv=_csv(out, step),
               resume=resume, progress=progress, log=log, tensorboard_dir=_tb(out))


def _ck(out, step):
    return None if out is None else Path(out) / "checkpoints" / f"{step}.pt"


def _csv(out, step):
    return None if out is None else Path(out) / "metrics" / f"{step}.csv"


def _tb(out):
    return None if out is None else Path(out) / "tensorboard"
