"""`gaitcast bench memd`: MEMD masks over one subject's recordings (the time the Table VIII grid's
MEMD variants spend per subject), against the double-threshold masks of the same recordings in the
same run; optionally the figure of docs/model.md (DT and MEMD masks side by side)."""
from __future__ import annotations

import time
import warnings

import numpy as np

from gaitcast.apps.bench._common import add_json_arg, write_json
from gaitcast.data import load_dataset, memd as M
from gaitcast.data.labels import gait_labels
from gaitcast.data.masks import rectified, subject_mask
from gaitcast.data.synth import generate
from gaitcast.errors import ConfigError
from gaitcast.evaluation.protocols import slice_recording


def register(sub) -> None:
    p = sub.add_parser("memd", help="MEMD masks of one subject's recordings vs double-threshold masks")
    p.add_argument("--data", help="a dataset (default: one subject of the synthetic default, 16 x 60 s, generated)")
    p.add_argument("--subject", help="subject in --data (default: the first)")
    p.add_argument("--seconds", type=float, default=20.0,
                   help="seconds of each recording decomposed (default 20, as the grid's oracle variants; 0 = all)")
    p.add_argument("--figure", help="also write the DT / MEMD (stride IMF) / MEMD (antepenultimate IMF) masks "
                                    "side by side to this PNG (the antepenultimate needs a full decomposition)")
    add_json_arg(p)
    p.set_defaults(func=_run)


def _cut(rec, seconds):

    if not seconds or rec.emg.shape[0] <= seconds * rec.emg_fs:
        return rec
    return slice_recording(rec, 0, int(round(seconds * rec.emg_fs)), "memd")


def _run(args) -> int:


    if args.data:

        ds = load_dataset(args.data)
        subj = args.subject or ds.subjects()[0]
        recs = [r for r in ds if r.subject == subj]
        if not recs:

            raise ConfigError(f"subject {subj!r} is not in {args.data}; subjects: {ds.subjects()}")
        src = f"{args.data} subject {subj}"
    else:


        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            recs = list(generate(subjects=1, seed=0))
        src = "synthetic default, one subject (4 speeds x 4 trials x 60 s, 8 channels at 1200 Hz)"
    cut = [_cut(r, args.seconds) for r in recs]
    t0, c0 = time.perf_counter(), time.process_time()
    dt = subject_mask(cut)
    t_dt, c_dt = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    mm = M.subject_memd_mask(cut)
    t_mm, c_mm = time.perf_counter() - t0, time.process_time() - c0
    secs = sum(r.emg.shape[0] / r.emg_fs for r in cut)
    fig = {"source": src, "recordings": len(cut), "seconds_decomposed": round(secs, 1),
           "channels": len(recs[0].channels), "memd_wall_s": round(t_mm, 3), "memd_cpu_s": round(c_mm, 3),
           "dt_wall_s": round(t_dt, 3), "dt_cpu_s": round(c_dt, 3),
           "memd_over_dt_cpu": round(c_mm / max(c_dt, 1e-9), 1),
           "dt_memd_mask_correlation_median": round(float(np.median(
               [np.corrcoef(dt[:, c], mm[:, c])[0, 1] for c in range(dt.shape[1])])), 3)}
    print(f"{src}: {len(cut)} recordings, {secs:.0f} s decomposed")
    print(f"MEMD masks: {t_mm:.2f} s wall, {c_mm:.2f} s CPU; double-threshold masks: {t_dt:.2f} s wall, "
          f"{c_dt:.2f} s CPU; MEMD / DT CPU time {fig['memd_over_dt_cpu']}x")
    print(f"median per-channel correlation of the two masks over the cycle: {fig['dt_memd_mask_correlation_median']}")
    if args.figure:
        fig.update(_figure(args.figure, recs[0], cut, dt, mm))
        print(f"wrote {args.figure}")
    write_json(args.json, fig)
    return 0


def _figure(path, rec0, cut, dt, mm) -> dict:
    """DT, MEMD (stride IMF) and MEMD (antepenultimate IMF) masks of the subject; the IMFs' mean
    frequencies of the first recording's full decomposition, to show where each choice lands."""
    import matplotlib  # deferred: matplotlib (--figure only)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (--figure only)


    lab = gait_labels(cut[0])
    rect = rectified(cut[0])
    _, res, efs, _ = M.memd_activation(rect, cut[0].emg_fs, lab.cycles, "stride", stop_below=None)
    freqs = [M.mean_frequency(c, efs) for c in res.components()]
    _, stride_idx = M.pick_imf(res, "stride", efs, M.stride_frequency(lab.cycles, cut[0].emg_fs))
    ante = M.subject_memd_mask(cut, which="antepenultimate", stop_below=None)
    ch = list(rec0.channels)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, m, title in ((axes[0], dt, "double threshold (DT)"),
                         (axes[1], mm, f"MEMD, stride-scale IMF (IMF {stride_idx + 1}, {freqs[stride_idx]:.2f} Hz)"),
                         (axes[2], ante, f"MEMD, antepenultimate (IMF {len(freqs) - 2}, {freqs[-3]:.2f} Hz)")):
        im = ax.imshow(m.T, aspect="auto", cmap="magma", vmin=0, vmax=1, extent=(0, 1, len(ch) - 0.5, -0.5))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("gait phase (0 = swing flexion peak)")
        ax.set_yticks(range(len(ch)), ch)
    fig.colorbar(im, ax=axes, fraction=0.02)
    fig.suptitle(f"subject {rec0.subject}: principal masks, {len(cut)} recordings", fontsize=10)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return {"imf_mean_frequencies_hz": [round(f, 3) for f in freqs], "stride_imf_index": stride_idx + 1,
            "stride_hz": round(M.stride_frequency(lab.cycles, cut[0].emg_fs), 3)}
