"""Figures of `gaitcast explain`: Fig. 10 (heatmaps) and Fig. 11 (shares by phase). matplotlib, Agg."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib  # deferred: matplotlib (figures only)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (figures only)

    return plt


def fig10(path: Path, channels, fs: float, raw, filtered, attr_raw, attr_filtered, title: str) -> Path:
    """Four channels x time heatmaps of one window: input before / after the filter, contributions
    without / with it (contributions on a symmetric colour scale shared by both panels)."""
    plt = _plt()
    panels = [("input (z-scored), before the filter", raw, "viridis", None),
              ("input after the activation filter", filtered, "viridis", None),
              ("DeepLIFT contribution, without filter", attr_raw, "RdBu_r", "sym"),
              ("DeepLIFT contribution, with filter", attr_filtered, "RdBu_r", "sym")]
    lim = max(float(np.abs(attr_raw).max()), float(np.abs(attr_filtered).max() if attr_filtered is not None else 0)) or 1.0
    fig, axes = plt.subplots(2, 2, figsize=(12, 6), sharex=True, sharey=True)
    L = raw.shape[1]
    ext = (0, L / fs, len(channels) - 0.5, -0.5)
    for ax, (name, a, cmap, sym) in zip(axes.ravel(), panels):
        if a is None:
            ax.set_axis_off()
            ax.set_title(f"{name}: no filter in this run", fontsize=9)
            continue
        kw = {"vmin": -lim, "vmax": lim} if sym else {}
        im = ax.imshow(a, aspect="auto", cmap=cmap, extent=ext, interpolation="nearest", **kw)
        ax.set_title(name, fontsize=9)
        ax.set_yticks(range(len(channels)), channels)
        fig.colorbar(im, ax=ax, fraction=0.04)
    for ax in axes[-1]:
        ax.set_xlabel("time in window (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def fig11(path: Path, channels, table: dict, title: str) -> Path:
    """Grouped bars: share per muscle in stance and swing; `table` {(filter, phase): (C,) shares}."""
    plt = _plt()
    keys = [k for k in (("with", "stance"), ("with", "swing"), ("without", "stance"), ("without", "swing"))
            if k in table]
    x = np.arange(len(channels))
    wd = 0.8 / max(1, len(keys))
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(channels)), 3.6))
    colours = {"stance": "#2b6cb0", "swing": "#dd6b20"}
    for i, k in enumerate(keys):
        ax.bar(x + (i - (len(keys) - 1) / 2) * wd, table[k], wd, color=colours[k[1]],
               alpha=1.0 if k[0] == "with" else 0.45, hatch=None if k[0] == "with" else "//",
               label=f"{k[1]}, {k[0]} filter")
    ax.set_xticks(x, channels)
    ax.set_ylabel("share of |contribution|")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
