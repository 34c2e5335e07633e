"""`gaitcast explain`: DeepLIFT attributions of a trained run's predicted angle on a dataset's
recordings, with and without the activation filter; Fig. 10 heatmaps, Fig. 11 shares by gait
phase, shares.csv and explain.md (docs/model.md, "Explaining predictions").

Reference input (DeepLIFT's baseline): the all-zero z-scored window, i.e. every channel at its
calibration mean (the z-score statistics are the run's for that subject), filtered with the same
per-sample weights as the input when the filter is on (0 stays 0).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import torch

from gaitcast import dsp
from gaitcast.data import load_dataset
from gaitcast.data.labels import gait_labels
from gaitcast.data.windows import window_starts, window_view
from gaitcast.errors import ConfigError, DataError
from gaitcast.training.explain import deeplift, figures, shares
from gaitcast.training.masking import mask_slices
from gaitcast.training.pipeline import thin
from gaitcast.training.predict import predict
from gaitcast.training.run_folder import load_run


def _recordings(ds, run, key):
    if key:
        subj, _, trial = key.partition("/")
        hit = [r for r in ds if r.subject == subj and (not trial or r.trial == trial)]
        if not hit:
            raise ConfigError(f"recording {key!r} is not in the data; use SUBJECT/TRIAL, e.g. "
                              f"{ds[0].subject}/{ds[0].trial}")
        return hit
    if run.target is not None:
        hit = [r for r in ds if r.subject == run.target]
        if hit:
            return hit
    return [ds[0]]


def _windows(run, rec, max_windows: int):

    L, _, H = run.spec.samples(run.fs)
    lab = gait_labels(rec)
    starts = window_starts(rec.emg.shape[0], run.fs, run.spec, lab.valid)
    starts = starts[thin(np.arange(starts.size), max_windows)]
    if starts.size == 0:
        raise DataError(f"recording {rec.key} has no labelled window of {L} samples")
    mean, std = run.stats_for(rec.subject)
    z = dsp.preprocess(rec.emg, run.design, mean, std)
    x = np.ascontiguousarray(window_view(z, L)[starts], dtype=np.float32)
    return x, starts, starts + L - 1 + H, lab


def filter_weights(run, x, subject):
    """The activation filter's per-sample weights m / (RMS(m) + 1e-6) (N, C, L) for the windows x,
    the mask slices cut at the timing predictor's phases (as `predict` does), or None without C."""


    if not run.uses_filter or run.timing is None:
        return None
    L = x.shape[2]
    mask = torch.from_numpy(np.asarray(run.mask_for(subject), np.float32))[None]
    out = []
    with torch.no_grad():
        for i in range(0, x.shape[0], 256):
            xi = torch.from_numpy(x[i:i + 256])
            ph = run.timing.phases(xi).double()
            sl = mask_slices(mask, np.zeros(xi.shape[0], np.int64), ph[:, 0], ph[:, 1], L).double().numpy()
            rms = np.sqrt(np.mean(sl * sl, axis=(1, 2), keepdims=True))
            out.append(sl / (rms + 1e-6))
    return np.concatenate(out)


def explain(run_path, data, out, recording: str | None = None, max_windows: int = 300, fmt: str | None = None,
            log=print) -> dict:

    run = load_run(run_path)
    if not deeplift.supports(run.model):
        raise ConfigError(f"gaitcast explain needs a model with the Table I encoder (proposed or baseline); "
                          f"{run_path} holds {type(run.model).__name__}")
    ds = load_dataset(data, format=fmt)
    recs = _recordings(ds, run, recording)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    m64 = deeplift.prepare(run.model)
    L = run.window_length
    C = len(run.channels)
    ref = np.zeros((C, L))
    tot = {"without": [], "with": []}
    phase, incyc = [], []
    worst = 0.0
    pred_diff = 0.0
    fig10_done = 0
    figs = []
    n_total = 0
    for rec in recs:
        if tuple(rec.channels) != tuple(run.channels):
            raise DataError(f"recording {rec.key} has channels {list(rec.channels)}; the run was trained on "
                            f"{list(run.channels)}")
        x, starts, label_idx, lab = _windows(run, rec, max_windows)
        w = filter_weights(run, x, rec.subject)
        a0, f0, r0 = deeplift.attribute(m64, x, ref)
        worst = max(worst, float(np.max(np.abs(a0.sum(axis=(1, 2)) - (f0 - r0)))))
        tot["without"].append(shares.channel_totals(a0))
        a1 = None
        if w is not None:
            a1, f1, r1 = deeplift.attribute(m64, x, ref, w)
            worst = max(worst, float(np.max(np.abs(a1.sum(axis=(1, 2)) - (f1 - r1)))))
            tot["with"].append(shares.channel_totals(a1))

        p = predict(run, rec, starts)
        pred_diff = max(pred_diff, float(np.max(np.abs(p["angle"] - (f1 if w is not None else f0)))))
        st = shares.stance_mask(lab, label_idx)
        ok = shares.in_cycle(lab, label_idx)
        phase.append(st)
        incyc.append(ok)
        n_total += x.shape[0]
        if fig10_done < 1:
            for name, sel in (("stance", st & ok), ("swing", ~st & ok)):
                pos = np.flatnonzero(sel)
                if pos.size == 0:
                    continue
                i = int(pos[pos.size // 2])
                f = out / f"fig10_{name}.png"
                figures.fig10(f, run.channels, run.fs, x[i], None if w is None else x[i] * w[i], a0[i],
                              None if a1 is None else a1[i],
                              f"{rec.key}, window at {starts[i] / run.fs:.2f} s, predicted angle in {name}")
                figs.append(f.name)
            fig10_done += 1
    st, ok = np.concatenate(phase), np.concatenate(incyc)
    table = {}
    rows = []
    for filt in ("with", "without"):
        if not tot[filt]:
            continue
        t = np.concatenate(tot[filt])
        for ph, sel in (("stance", st & ok), ("swing", ~st & ok), ("all", np.ones(st.size, bool))):
            s = shares.shares(t, sel)
            if ph != "all":
                table[(filt, ph)] = s
            for c, name in enumerate(run.channels):
                rows.append({"filter": filt, "phase": ph, "channel": name, "share": float(s[c]),
                             "windows": int(sel.sum())})
    with open(out / "shares.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=["filter", "phase", "channel", "share", "windows"])
        wr.writeheader()
        wr.writerows(rows)
    figures.fig11(out / "fig11_shares.png", run.channels, table,
                  f"share of |DeepLIFT contribution| per muscle ({', '.join(r.key for r in recs[:3])}"
                  f"{', ...' if len(recs) > 3 else ''})")
    summary = {"run": str(run_path), "data": str(data), "recordings": [r.key for r in recs],
               "model": type(run.model).__name__, "variant": str(run.config["model"]["variant"]),
               "filter": run.uses_filter, "windows": n_total, "stance_windows": int((st & ok).sum()),
               "swing_windows": int((~st & ok).sum()), "completeness_max_abs_error_deg": worst,
               "twin_vs_predict_max_abs_diff_deg": pred_diff,
               "shares": {f"{k[0]}/{k[1]}": dict(zip(run.channels, map(float, v))) for k, v in table.items()}}
    (out / "explain.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "explain.md").write_text(_markdown(summary, table, run.channels, figs))
    log(f"explain: {n_total} windows of {len(recs)} recording(s); summation-to-delta error "
        f"{worst:.2e} deg; wrote {out}/explain.md")
    return summary


def _markdown(s, table, channels, figs) -> str:
    lines = [f"# DeepLIFT attributions: {s['run']}", "",
             f"- data {s['data']}, recording(s) {', '.join(s['recordings'])}; {s['windows']} windows "
             f"({s['stance_windows']} predicting a stance sample, {s['swing_windows']} a swing sample)",
             f"- model {s['model']}, variant {s['variant']}, activation filter {'on' if s['filter'] else 'off'}",
             "- reference input: the all-zero z-scored window (every channel at its calibration mean), "
             "filtered with the input's own weights when the filter is on",
             f"- summation-to-delta: max |sum of contributions - (f(x) - f(reference))| = "
             f"{s['completeness_max_abs_error_deg']:.2e} deg; DeepLIFT twin vs `predict`: max |diff| "
             f"{s['twin_vs_predict_max_abs_diff_deg']:.2e} deg", "",
             "Share of the total absolute contribution per muscle (Fig. 11):", "",
             "| filter | phase | " + " | ".join(channels) + " |",
             "|---|---|" + "---|" * len(channels)]
    for (filt, ph), v in table.items():
        lines.append(f"| {filt} | {ph} | " + " | ".join(f"{x:.3f}" for x in v) + " |")
    lines += ["", "![Fig. 11](fig11_shares.png)", ""]
    lines += [f"![{f}]({f})" for f in figs]
    return "\n".join(lines) + "\n"
