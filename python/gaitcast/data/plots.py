"""Figures (PNG): the decoupling view of a recording (paper Fig. 2) and a subject's activation heat
map over the gait cycle (Fig. 3/4)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib  # deferred: matplotlib (figures only)

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt  # deferred: matplotlib (figures only)

    return plt


def plot_decoupling(rec, labels, out, seconds: float = 8.0) -> Path:
    """Angle with per-cycle peaks and valleys, then G, then mu and sigma, over the first cycles."""
    plt = _plt()
    fs = rec.emg_fs
    start = int(labels.cycles[0, 0]) if labels.n_cycles else 0
    stop = min(labels.angle.size, start + int(seconds * fs))
    t = np.arange(start, stop) / fs
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    ax[0].plot(t, labels.angle[start:stop], color="k", lw=1, label="knee angle")
    sel = (labels.cycles[:, 0] >= start) & (labels.cycles[:, 0] < stop)
    for (s, e), pk, vl in zip(labels.cycles[sel], labels.peaks[sel], labels.valleys[sel]):
        seg = labels.angle[s:e]
        ax[0].plot(s / fs + np.argmax(seg) / fs, pk, "rv")
        ax[0].plot(s / fs + np.argmin(seg) / fs, vl, "b^")
        ax[0].axvline(s / fs, color="0.85", lw=0.8)
    ax[0].set_ylabel("angle (deg)")
    ax[0].set_title(f"{rec.key}: gait kinematic decoupling  (red: theta_peak, blue: theta_valley)")
    ax[1].plot(t, labels.pattern[start:stop], color="C2")
    ax[1].set_ylabel("pattern G")
    ax[1].set_ylim(-1.1, 1.1)
    ax[2].plot(t, labels.mu[start:stop], label="mu (amplitude)")
    ax[2].plot(t, labels.sigma[start:stop], label="sigma (offset)")
    ax[2].set_ylabel("deg")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(loc="upper right")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_mask(mask, channels, out, title: str = "principal activation mask") -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(channels) + 1.5))
    im = ax.imshow(np.asarray(mask).T, aspect="auto", cmap="viridis", vmin=0, vmax=1,
                   extent=(0, 100, len(channels) - 0.5, -0.5))
    ax.set_yticks(range(len(channels)), channels)
    ax.set_xlabel("gait cycle (%; 0 = swing flexion peak)")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label="fraction of cycles active")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
