"""Table VIII: the activation mask's upper limits (model `oracle`, gaitcast.training.oracle) beside
the paper's figures, from results.json cells."""
from __future__ import annotations

from gaitcast.evaluation import metrics

# Fu et al., Table VIII: per-subject RMSE mean (std) in degrees; the paper gives the means only here.
PAPER = {"DT_I": 2.59, "DT_W": 2.79, "MEMD_I": 2.53, "MEMD_W": 2.73}
ORDER = ("DT_I", "DT_W", "MEMD_I", "MEMD_W")


def has_oracle(v) -> bool:
    return any(c["model"] == "oracle" for c in v.cells)


def table_oracle(v, k: int) -> str:
    """Rows: the proposed model (main variant) and proposed A (the network the oracle variants
    share), then each oracle variant, with the Wilcoxon test against the proposed model."""
    from gaitcast.evaluation.report import _p, label, stat, table

    prop = v.find("proposed", k)
    rows = []
    for var in (v.main_variant, "A"):
        c = v.find("proposed", k, variant=var)
        if c is not None and (var == v.main_variant or c is not prop):
            rows.append([label(c), metrics.fmt_mean_std(stat(c, "rmse")), metrics.fmt_mean_std(stat(c, "r2"), 3),
                         _p(c, prop) if c is not prop else "ref.", "–", len(c["per_subject"])])
    for var in ORDER:
        c = next((c for c in v.cells if c["model"] == "oracle" and c["variant"] == var and c["k"] == k), None)
        if c is None:
            continue
        rows.append([f"oracle {var}", metrics.fmt_mean_std(stat(c, "rmse")), metrics.fmt_mean_std(stat(c, "r2"), 3),
                     _p(c, prop), f"{PAPER[var]:.2f}", len(c["per_subject"])])
    return table(["model", "RMSE (deg)", "R2", f"p vs proposed {v.main_variant} (median ΔRMSE; wins)",
                  "paper RMSE (deg)", "subjects"], rows)


def oracle_ks(v) -> list[int]:
    return sorted({c["k"] for c in v.cells if c["model"] == "oracle"})
