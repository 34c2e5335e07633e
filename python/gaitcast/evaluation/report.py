"""EXP/report.md and its PNG figures, generated from results.json and the stored predictions.

Tables (the paper's numbering): II models, III per subject and speed, V ablation x target trials,
VI activation thresholds, VII decoupled components, plus errors near flexion peaks / extension
valleys versus elsewhere. Every cell is "mean (std) over subjects"; seeds are averaged per subject
first. The paired test is Wilcoxon signed-rank over subjects against the reference model (the
`reference` of the grid, default the spatio-temporal CNN `baseline`) at the same target trials.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitcast import metrics
from gaitcast.errors import ConfigError
from gaitcast.evaluation.protocols import _natural
from gaitcast.evaluation.models import normalise_variant
from gaitcast.evaluation import table8
import json

FIG7_SECONDS = 6.0


# ---------------------------------------------------------------- cells, seeds averaged
def collapse(results: dict) -> list[dict]:
    """Cells with seeds averaged per subject: keys (model, variant, k, threshold)."""
    groups: dict = {}
    for c in results["cells"]:
        groups.setdefault((c["model"], c["variant"], c["target_trials"], c["threshold"]), []).append(c)
    out = []
    for (m, v, k, t), cs in groups.items():
        subjects = sorted({s for c in cs for s in c["per_subject"]})
        per = {}
        for s in subjects:
            ds = [c["per_subject"][s] for c in cs if s in c["per_subject"]]
            d = {}
            for name in ("rmse", "nrmse", "r2", "mae", "pattern_rmse", "mu_rmse", "sigma_rmse"):
                vals = [x[name] for x in ds if x.get(name) is not None]
                if vals:
                    d[name] = float(np.mean(vals))
            for r in ("peak", "valley", "elsewhere"):
                vals = [x["extrema"][r] for x in ds if x["extrema"].get(r) is not None]
                d[r] = float(np.mean(vals)) if vals else None
            speeds = sorted({sp for x in ds for sp in x.get("per_speed", {})})
            d["per_speed"] = {sp: float(np.mean([x["per_speed"][sp]["rmse"] for x in ds if sp in x["per_speed"]]))
                              for sp in speeds}
            per[s] = d
        out.append({"model": m, "variant": v, "k": k, "threshold": t, "seeds": sorted(c["seed"] for c in cs),
                    "per_subject": per, "units": [u for c in cs for u in c["units"]],
                    "n_failed": sum(c["n_failed"] for c in cs),
                    "mask_source": next((c["mask_source"] for c in cs if c.get("mask_source")), None)})
    return out


def stat(cell: dict, name: str) -> dict:
    return metrics.mean_std([d.get(name) for d in cell["per_subject"].values()])


def label(cell: dict) -> str:
    if cell["model"] == "oracle":
        return f"oracle {cell['variant']}"
    if cell["model"] != "proposed":
        return cell["model"]
    t = "" if cell["threshold"] == "-" else f", {cell['threshold']}"
    return f"proposed {cell['variant']}{t}"


def _p(cell, ref, name="rmse") -> str:
    if ref is None or cell is ref:
        return "ref." if cell is ref else "–"
    t = metrics.paired_test({s: d[name] for s, d in cell["per_subject"].items() if name in d},
                            {s: d[name] for s, d in ref["per_subject"].items() if name in d})
    if t["p"] is None:
        return "–"
    wins = sum(1 for s in cell["per_subject"] if s in ref["per_subject"]
               and cell["per_subject"][s][name] < ref["per_subject"][s][name])
    return f"{t['p']:.3g} ({'−' if t['median_diff'] < 0 else '+'}{abs(t['median_diff']):.2f}; {wins}/{t['n']})"


def table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    out += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    return "\n".join(out)


# ---------------------------------------------------------------- choosing rows
class View:
    """The collapsed cells of a run and the choices every table shares."""
    def __init__(self, results: dict):
        self.results = results
        self.cells = collapse(results)
        self.reference = results.get("reference") or "baseline"
        g = results.get("grid", {})
        ks = sorted({c["k"] for c in self.cells})
        self.ks = ks
        # The main k: where the grid compares the most models (the largest such k on a tie).
        n_models = {k: len({c["model"] for c in self.cells if c["k"] == k}) for k in ks}
        self.k_main = max(ks, key=lambda k: (n_models[k], k)) if ks else 0
        variants = [v for v in (g.get("variants") or []) if v]

        self.main_variant = "ABC"
        for var in variants:  # the first variant that is the proposed model's (not e.g. an oracle's)
            try:
                self.main_variant = normalise_variant("proposed", var)
                break
            except ConfigError:
                continue
        thr = [str(t).lower() for t in (g.get("thresholds") or ["mean"])]
        self.main_threshold = "mean" if "mean" in thr else thr[0]
        self.models = list(dict.fromkeys(c["model"] for c in self.cells))

    def find(self, model, k, variant=None, threshold=None):
        for c in self.cells:
            if c["model"] != model or c["k"] != k:
                continue
            if model == "proposed":
                if c["variant"] != (variant or self.main_variant):
                    continue
                if c["threshold"] not in ("-", threshold or self.main_threshold):
                    continue
            return c
        return None

    @property
    def k_thresholds(self) -> int:
        """The k where the threshold study ran: most thresholds of the main variant (k_main on a tie)."""
        n = {k: len({c["threshold"] for c in self.cells if c["model"] == "proposed" and c["k"] == k
                     and c["variant"] == self.main_variant}) for k in self.ks}
        return max(self.ks, key=lambda k: (n[k], k == self.k_main, k)) if self.ks else self.k_main

    def ref(self, k):
        return self.find(self.reference, k)

    def main_rows(self, k):
        return [c for c in (self.find(m, k) for m in self.models) if c is not None]


# ---------------------------------------------------------------- tables
def table_models(v: View, k: int) -> str:
    ref = v.ref(k)
    rows = []
    for c in v.main_rows(k):
        rows.append([label(c), metrics.fmt_mean_std(stat(c, "rmse")), metrics.fmt_mean_std(stat(c, "nrmse"), 3),
                     metrics.fmt_mean_std(stat(c, "r2"), 3), metrics.fmt_mean_std(stat(c, "mae")),
                     _p(c, ref), len(c["per_subject"])])
    return table(["model", "RMSE (deg)", "NRMSE", "R2", "MAE (deg)", f"p vs {v.reference} (median ΔRMSE; wins)",
                  "subjects"], rows)


def table_subject_speed(v: View, k: int) -> str:
    ref = v.ref(k)
    prop = v.find("proposed", k) or next((c for c in v.main_rows(k) if c is not ref), None)
    cells = [c for c in (prop, ref) if c is not None]
    if not cells:
        return "(no finished cells)"
    speeds = sorted({sp for c in cells for d in c["per_subject"].values() for sp in d["per_speed"]},
                    key=lambda s: (s == "all", float(s) if s != "all" else 0))
    if speeds == ["all"]:
        speeds = []  # no speed recorded: the last column says it all
    subjects = sorted({s for c in cells for s in c["per_subject"]}, key=_natural)
    rows = []
    for s in subjects:
        row = [s]
        for sp in speeds:
            vals = []
            for c in cells:
                x = c["per_subject"].get(s, {}).get("per_speed", {}).get(sp)
                vals.append("–" if x is None else f"{x:.2f}")
            row.append(" / ".join(vals))
        row.append(" / ".join(f"{c['per_subject'][s]['rmse']:.2f}" if s in c["per_subject"] else "–" for c in cells))
        rows.append(row)
    mean_row = ["mean (std)"]
    for sp in speeds:
        mean_row.append(" / ".join(metrics.fmt_mean_std(metrics.mean_std(
            [d["per_speed"].get(sp) for d in c["per_subject"].values()])) for c in cells))
    mean_row.append(" / ".join(metrics.fmt_mean_std(stat(c, "rmse")) for c in cells))
    rows.append(mean_row)
    if len(cells) == 2:  # the paired test of the two columns, per speed and overall
        a, b = cells
        p_row = [f"p (Wilcoxon, {label(a)} vs {label(b)})"]
        for sp in speeds:
            t = metrics.paired_test({s: d["per_speed"][sp] for s, d in a["per_subject"].items() if sp in d["per_speed"]},
                                    {s: d["per_speed"][sp] for s, d in b["per_subject"].items() if sp in d["per_speed"]})
            p_row.append("–" if t["p"] is None else f"{t['p']:.3g}")
        t = metrics.paired_test({s: d["rmse"] for s, d in a["per_subject"].items()},
                                {s: d["rmse"] for s, d in b["per_subject"].items()})
        p_row.append("–" if t["p"] is None else f"{t['p']:.3g}")
        rows.append(p_row)
    head = ["subject"] + [f"{sp} km/h" if sp != "all" else "all" for sp in speeds] + ["all speeds"]
    return f"RMSE (deg), {' / '.join(label(c) for c in cells)}\n\n" + table(head, rows)


def table_ablation(v: View) -> str:
    variants = list(dict.fromkeys(c["variant"] for c in v.cells if c["model"] == "proposed"))
    if not variants:
        return "(the grid has no proposed-model cells)"
    rows = []
    for var in variants:
        row = [f"proposed {var}"]
        for k in v.ks:
            c = v.find("proposed", k, variant=var)
            row.append("–" if c is None else f"{metrics.fmt_mean_std(stat(c, 'rmse'))} · p {_p(c, v.ref(k)).split(' ')[0]}")
        rows.append(row)
    ref_row = [f"{v.reference} (reference)"]
    for k in v.ks:
        c = v.ref(k)
        ref_row.append("–" if c is None else metrics.fmt_mean_std(stat(c, "rmse")))
    rows.append(ref_row)
    return table(["variant"] + [f"k = {k}" for k in v.ks], rows)


def table_thresholds(v: View, k: int) -> str:
    thr = [t for t in ("q1", "mean", "q3") if any(c["model"] == "proposed" and c["threshold"] == t for c in v.cells)]
    if not thr:
        return "(no proposed-model cells with an activation mask in the grid)"
    rows = []
    for t in thr:
        c = v.find("proposed", k, threshold=t)
        if c is None:
            continue
        rows.append([{"q1": "Q1", "mean": "mean (the paper's Q2)", "q3": "Q3"}[t], metrics.fmt_mean_std(stat(c, "rmse")),
                     metrics.fmt_mean_std(stat(c, "nrmse"), 3), metrics.fmt_mean_std(stat(c, "r2"), 3),
                     _p(c, v.ref(k))])
    return table(["threshold", "RMSE (deg)", "NRMSE", "R2", f"p vs {v.reference}"], rows)


def table_components(v: View, k: int) -> str:
    rows = []
    for c in v.cells:
        if c["k"] != k or not any("pattern_rmse" in d for d in c["per_subject"].values()):
            continue
        rows.append([label(c), metrics.fmt_mean_std(stat(c, "pattern_rmse"), 3),
                     metrics.fmt_mean_std(stat(c, "mu_rmse")), metrics.fmt_mean_std(stat(c, "sigma_rmse")),
                     metrics.fmt_mean_std(stat(c, "rmse")), _p(c, v.ref(k))])
    if not rows:
        return "(no decoupled model (switch A) in the grid)"
    return table(["model", "G RMSE", "μ RMSE (deg)", "σ RMSE (deg)", "angle RMSE (deg)",
                  f"angle RMSE p vs {v.reference}"], rows)


def table_extrema(v: View, k: int) -> str:
    rows = []
    for c in v.main_rows(k):
        rows.append([label(c)] + [metrics.fmt_mean_std(stat(c, r)) for r in ("peak", "valley", "elsewhere")])
    return table(["model", "near flexion peaks", "near extension valleys", "elsewhere"], rows)


# ---------------------------------------------------------------- figures
def _plt():
    import matplotlib  # deferred: matplotlib (figures only)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (figures only)

    return plt


def fig_curves(v: View, store, k: int, path: Path) -> str | None:
    """Fig. 7 analogue: true and predicted angle of every model on the same test stretch."""
    rows = v.main_rows(k)
    if not rows:
        return None
    subject = sorted(rows[0]["per_subject"])[0] if rows[0]["per_subject"] else None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4))
    drawn_truth = False
    fs = v.results["dataset"].get("emg_fs") or 1000.0
    for c in rows:
        pred = _unit_predictions(store, c, subject)
        if pred is None:
            continue
        sel = np.flatnonzero(pred["rec"] == 0)
        idx = pred["label_index"][sel]
        keep = sel[idx - idx[0] <= FIG7_SECONDS * fs]
        t = (pred["label_index"][keep] - pred["label_index"][keep][0]) / fs
        if not drawn_truth:
            ax.plot(t, pred["angle_true"][keep], color="k", lw=2.2, label="true")
            drawn_truth = True
        ax.plot(t, pred["angle_pred"][keep], lw=1.2, label=label(c))
    if not drawn_truth:
        plt.close(fig)
        return None
    ax.set_xlabel("time in the test part (s)")
    ax.set_ylabel("knee angle (deg, flexion +)")
    ax.set_title(f"subject {subject}, k = {k}: true and predicted angle {v.results.get('horizon_ms', 50):g} ms ahead")
    ax.legend(fontsize=8, ncol=3)
    return _save(plt, fig, path)


def _unit_predictions(store, cell, subject):
    for h in cell["units"]:
        try:
            cfg = json.loads((store.dir(h) / "config.json").read_text())
            if cfg["target"] == subject and store.state(h) == "done":
                return store.predictions(h)
        except FileNotFoundError:
            continue
    return None



def _save(plt, fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name

def fig_subject_bars(v: View, k: int, path: Path) -> str | None:
    rows = v.main_rows(k)
    if not rows:
        return None
    subjects = sorted({s for c in rows for s in c["per_subject"]}, key=_natural)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(subjects) * len(rows) / 2), 3.8))
    w = 0.8 / len(rows)
    x = np.arange(len(subjects))
    for i, c in enumerate(rows):
        ax.bar(x + i * w, [c["per_subject"].get(s, {}).get("rmse", np.nan) for s in subjects], w, label=label(c))
    ax.set_xticks(x + 0.4 - w / 2, subjects, rotation=45, fontsize=8)
    ax.set_ylabel("RMSE (deg)")
    ax.set_title(f"per-subject RMSE, k = {k}")
    ax.legend(fontsize=7, ncol=4)
    return _save(plt, fig, path)


def fig_ablation(v: View, path: Path) -> str | None:
    variants = list(dict.fromkeys(c["variant"] for c in v.cells if c["model"] == "proposed"))
    if len(v.ks) < 2 or not variants:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for var in variants:
        ys = [stat(c, "rmse")["mean"] if (c := v.find("proposed", k, variant=var)) else np.nan for k in v.ks]
        ax.plot(v.ks, ys, marker="o", label=f"proposed {var}")
    ref = [stat(c, "rmse")["mean"] if (c := v.ref(k)) else np.nan for k in v.ks]
    ax.plot(v.ks, ref, marker="s", color="k", ls="--", label=v.reference)
    ax.set_xlabel("target trials k")
    ax.set_ylabel("RMSE (deg), mean over subjects")
    ax.set_xticks(v.ks)
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


# ---------------------------------------------------------------- the document
def table_oracle(v, k: int) -> str:
    """Rows: the proposed model (main variant) and proposed A (the network the oracle variants
    share), then each oracle variant, with the Wilcoxon test against the proposed model."""
    prop = v.find("proposed", k)
    rows = []
    for var in (v.main_variant, "A"):
        c = v.find("proposed", k, variant=var)
        if c is not None and (var == v.main_variant or c is not prop):
            rows.append([label(c), metrics.fmt_mean_std(stat(c, "rmse")), metrics.fmt_mean_std(stat(c, "r2"), 3),
                         _p(c, prop) if c is not prop else "ref.", "–", len(c["per_subject"])])
    for var in table8.ORDER:
        c = next((c for c in v.cells if c["model"] == "oracle" and c["variant"] == var and c["k"] == k), None)
        if c is None:
            continue
        rows.append([f"oracle {var}", metrics.fmt_mean_std(stat(c, "rmse")), metrics.fmt_mean_std(stat(c, "r2"), 3),
                     _p(c, prop), f"{table8.PAPER[var]:.2f}", len(c["per_subject"])])
    return table(["model", "RMSE (deg)", "R2", f"p vs proposed {v.main_variant} (median ΔRMSE; wins)",
                  "paper RMSE (deg)", "subjects"], rows)


def sections(v: View, store=None, fig_dir: Path | None = None) -> list[tuple[str, str]]:
    """(title, markdown) of every table/figure; shared by report.md and docs/results.md."""
    k = v.k_main
    out = []
    out.append((f"Table II analogue: models (k = {k})", table_models(v, k)))
    if len(v.ks) > 1:
        for kk in v.ks:
            if kk != k:
                out.append((f"Models at k = {kk}", table_models(v, kk)))
    out.append((f"Table III analogue: per subject and speed (k = {k})", table_subject_speed(v, k)))
    out.append(("Table V analogue: ablation (switches A/B/C; R is gaitcast's) × target trials k", table_ablation(v)))
    kt = v.k_thresholds
    out.append((f"Table VI analogue: activation thresholds (proposed {v.main_variant}, k = {kt})", table_thresholds(v, kt)))
    out.append((f"Table VII analogue: decoupled components (k = {k})", table_components(v, k)))
    out.append((f"Errors near peaks and valleys (k = {k})", table_extrema(v, k)))
    if table8.has_oracle(v):
        for kk in table8.oracle_ks(v):
            out.append((f"Table VIII analogue: the mask's upper limits, true timing (k = {kk})", table_oracle(v, kk)))
    if store is not None and fig_dir is not None:
        figs = [fig_curves(v, store, k, fig_dir / "fig7_curves.png"),
                fig_subject_bars(v, k, fig_dir / "per_subject_rmse.png"),
                fig_ablation(v, fig_dir / "ablation_vs_k.png")]
        md = "\n\n".join(f"![{f}]({f})" for f in figs if f)
        if md:
            out.append(("Figures", md))
    return out


def notes(v: View) -> list[str]:
    r = v.results
    out = [f"Every value is mean (std) over subjects (population std); seeds are averaged per subject first.",
           f"p: two-sided Wilcoxon signed-rank test over subjects against `{v.reference}` at the same k, "
           "with the median per-subject difference (negative = lower error than the reference) and the "
           "number of subjects where the row beats the reference. With n subjects the smallest possible "
           f"p is 2/2^n (n = 5: 0.0625), so few subjects cannot reach 0.05.",
           f"Near a peak/valley: label sample within 5 % of the cycle's duration of the cycle's maximum/minimum."]
    if 0 in v.ks and any(c["model"] == "proposed" and c.get("mask_source") == "training-average" for c in v.cells):
        out.append("k = 0: the target has no calibration data, so the activation methods (B, C) use the "
                   "average of the training subjects' principal masks as the target's mask (the paper "
                   "leaves this column empty).")
    short = sorted({c["mask_source"] for c in v.cells if str(c.get("mask_source") or "").startswith("training-average (")})
    if short:
        out.append("Where a target's calibration part held no complete gait cycle, its mask fell back to the "
                   "training subjects' average as for k = 0 (results.json mask_source: " + "; ".join(short) + ").")
    p = r.get("protocol", {})
    if p.get("one_recording"):
        out.append(f"One recording per subject: the target's calibration part is the first "
                   f"{p.get('calib_fraction', 0.3):.0%} of its recording, cut into 3 equal pseudo-trials "
                   "(k of them used); every k tests the same stretch after a gap of one window + horizon.")
    pending = sum(c.get("n_pending", 0) for c in r.get("cells", []))
    if pending:
        out.append(f"{pending} unit(s) have not finished (the run was stopped before them): their cells "
                   "average fewer subjects; re-run the same command to complete them.")
    failed = r.get("failed") or []
    if failed:
        out.append(f"{len(failed)} unit(s) failed and are missing from the tables (results.json 'failed').")
    versions = r.get("run", {}).get("code_versions") or {}
    recorded = [ver for ver in versions if ver != "unrecorded"]
    if len(recorded) > 1:
        out.append("The finished units come from more than one code version ("
                   + ", ".join(f"{ver}: {n}" for ver, n in versions.items()) + "). The store's hash does not cover "
                   "the code: if a changed model or default touched these units, delete them and run again "
                   "(docs/evaluation.md).")
    elif recorded and "unrecorded" in versions:
        out.append(f"{versions['unrecorded']} unit(s) finished before gaitcast recorded code versions; the other "
                   f"{versions[recorded[0]]} ran with {recorded[0]}.")
    return out


def write_report(out, results: dict, store) -> Path:
    out = Path(out)
    v = View(results)
    d, p = results["dataset"], results.get("protocol", {})
    lines = [f"# Evaluation report", "",
             f"- dataset: `{d['path']}` ({len(d['subjects'])} subjects, {d['n_recordings']} recordings, "
             f"{len(d['channels'])} channels at {d['emg_fs']:g} Hz, fingerprint {d['fingerprint']})",
             f"- protocol: {p.get('name')}; window {results.get('window_ms'):g} ms, stride "
             f"{results.get('stride_ms'):g} ms, horizon {results.get('horizon_ms'):g} ms",
             f"- run {results['run']['run_id']}: {results['run']['units']} units, {results['run']['skipped']} "
             f"reused, {results['run']['done']} run, {results['run']['failed']} failed", ""]
    lines += [f"- {n}" for n in notes(v)]
    for title, md in sections(v, store, out):
        lines += ["", f"## {title}", "", md]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
