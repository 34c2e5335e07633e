"""Predictions of a trained run over recordings, and its accuracy on held-out ones."""
from __future__ import annotations


import numpy as np

from gaitcast.data.labels import angle_on_emg_timeline
from gaitcast.metrics import accuracy
from gaitcast.errors import DataError
from gaitcast import dsp
from gaitcast.data.windows import window_starts, window_view
from gaitcast.training.masking import activation_filter, mask_slices
from gaitcast.training.run_folder import TrainedRun


def predict(run: TrainedRun, recording, starts=None, subject=None, batch: int = 256) -> dict:
    """Per-window predictions for a recording. `starts`: window start samples (default: every stride,
    windows fully inside the recording). Stats and mask: the recording's subject's from the run (or
    `subject`'s), else the run's own. Returns arrays (N,): starts, label_index, angle, and for
    decoupled models pattern, mu, sigma; phase_start, phase_end when the timing predictor is used."""
    import torch  # deferred: torch (train extra)


    if tuple(recording.channels) != tuple(run.channels):
        raise DataError(f"recording {recording.key} has channels {list(recording.channels)}; the model was "
                        f"trained on {list(run.channels)} (same names, same order)")
    if recording.emg_fs != run.fs:
        raise DataError(f"recording {recording.key} is at {recording.emg_fs:g} Hz, the model at {run.fs:g} Hz")
    L, S, H = run.spec.samples(run.fs)
    n = recording.emg.shape[0]
    starts = window_starts(n, run.fs, run.spec) if starts is None else np.asarray(starts, np.int64)
    if starts.size and (starts.min() < 0 or starts.max() + L > n):
        raise DataError(f"window starts must lie in [0, {n - L}] for {recording.key}")
    who = subject or recording.subject
    mean, std = run.stats_for(who)
    z = dsp.preprocess(recording.emg, run.design, mean, std)
    view = window_view(z, L)
    mask = torch.from_numpy(np.asarray(run.mask_for(who), np.float32))[None]
    res = {k: [] for k in ("angle", "pattern", "mu", "sigma", "phase_start", "phase_end")}
    model, timing = run.model, run.timing
    model.eval()
    with torch.no_grad():
        for i in range(0, starts.size, batch):
            x = torch.from_numpy(np.ascontiguousarray(view[starts[i:i + batch]], dtype=np.float32))
            if run.uses_filter and timing is not None:
                ph = timing.phases(x).double()
                sl = mask_slices(mask, np.zeros(x.shape[0], np.int64), ph[:, 0], ph[:, 1], L)
                x = activation_filter(x, sl)
                res["phase_start"].append(ph[:, 0].numpy())
                res["phase_end"].append(ph[:, 1].numpy())
            out = model.denormalise(model(x))
            for k, v in out.items():
                res[k].append(v.double().numpy())
    pred = {k: np.concatenate(v) for k, v in res.items() if v}
    pred["starts"] = starts
    pred["label_index"] = starts + L - 1 + H
    return pred


def held_out_accuracy(run: TrainedRun, recordings, train_recordings) -> dict:
    """RMSE, NRMSE and R² (eqs. 10-12) of a trained run on held-out recordings, and of the mean
    predictor (the training recordings' mean angle: the floor a model must beat) on the same windows."""
    p_all, t_all = [], []
    for rec in recordings:
        pr = predict(run, rec)
        truth = angle_on_emg_timeline(rec)
        ok = pr["label_index"] < truth.size
        p_all.append(pr["angle"][ok])
        t_all.append(truth[pr["label_index"][ok]])
    pred = np.concatenate(p_all) if p_all else np.zeros(0)
    true = np.concatenate(t_all) if t_all else np.zeros(0)
    train_mean = float(np.nanmean(np.concatenate([angle_on_emg_timeline(r) for r in train_recordings])))
    return {"model": accuracy(pred, true), "mean_predictor": accuracy(np.full_like(true, train_mean), true),
            "n_windows": int(true.size)}
