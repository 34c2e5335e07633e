"""`gaitcast data info PATH` and `gaitcast data plot PATH --out DIR`."""
from __future__ import annotations

import warnings

from gaitcast.data.dataset_args import add_format_arg, dataset_options
from gaitcast.data import gait_labels, load_dataset, subject_mask
from gaitcast.data.plots import plot_decoupling, plot_mask
from gaitcast.errors import DataError
from pathlib import Path
import numpy as np


def register(sub) -> None:
    p = sub.add_parser("data", help="inspect a dataset (info, plot)")
    dsub = p.add_subparsers(dest="data_cmd", metavar="ACTION")
    info = dsub.add_parser("info", help="subjects, channels, rates, durations and detected strides")
    info.add_argument("path", metavar="PATH", help="native folder, UCI file/folder, CSV or C3D")
    add_format_arg(info)
    info.set_defaults(func=_info)
    plot = dsub.add_parser("plot", help="decoupling view (Fig. 2) and activation heat maps (Fig. 3/4), PNG")
    plot.add_argument("path", metavar="PATH")
    add_format_arg(plot)
    plot.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG files")
    plot.add_argument("--subject", action="append", help="subject(s) to plot (default: the first)")
    plot.add_argument("--threshold", default="mean", choices=("q1", "mean", "q3"))
    plot.add_argument("--seconds", type=float, default=8.0, help="length of the decoupling view")
    plot.set_defaults(func=_plot)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def _info(args) -> int:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = load_dataset(args.path, **dataset_options(args))
        print(f"{args.path}: {len(ds)} recording(s), {len(ds.subjects())} subject(s): {', '.join(ds.subjects())}")
        print(f"{'recording':<24}{'channels':<28}{'emg Hz':>8}{'angle Hz':>9}{'km/h':>6}{'dur s':>8}"
              f"{'strides':>8}{'stride s':>11}  notes")
        total = 0
        for r in ds:
            try:
                lab = gait_labels(r)
                d = np.diff(lab.cycles, axis=1).ravel() / r.emg_fs
                strides, dur = lab.n_cycles, f"{d.mean():.2f}±{d.std():.2f}"
                notes = ", ".join(f"{v} {k}" for k, v in lab.rejected.items())
            except DataError as exc:
                strides, dur, notes = 0, "-", str(exc).split(": ", 1)[-1][:60]
            total += strides
            speed = "-" if r.speed_kmh is None else f"{r.speed_kmh:g}"
            print(f"{r.key:<24}{','.join(r.channels):<28}{r.emg_fs:>8g}{r.angle_fs:>9g}{speed:>6}"
                  f"{r.duration_s:>8.1f}{strides:>8}{dur:>11}  {notes}")
        print(f"total: {sum(r.duration_s for r in ds):.1f} s, {total} strides")
    for w in caught:
        print(f"warning: {w.message}")
    return 0


def _plot(args) -> int:
    ds = load_dataset(args.path, **dataset_options(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    subjects = args.subject or ds.subjects()[:1]
    sub = ds.select(subjects=subjects)
    for s in subjects:
        recs = sub.select(subjects=[s]).recordings
        rec = recs[0]
        f1 = plot_decoupling(rec, gait_labels(rec), out / f"decoupling_{s}.png", args.seconds)
        m = subject_mask(recs, args.threshold)
        f2 = plot_mask(m, rec.channels, out / f"mask_{s}_{args.threshold}.png",
                       f"subject {s}: principal activation mask (threshold {args.threshold}, {len(recs)} recording(s))")
        print(f"wrote {f1}\nwrote {f2}")
    return 0
