"""Table VIII: the paper's figures for the activation mask's upper limits (model `oracle`,
gaitcast.training.oracle), and which cells of a results View hold them (the table itself is
report.table_oracle)."""
from __future__ import annotations

# Fu et al., Table VIII: per-subject RMSE mean (std) in degrees; the paper gives the means only here.
PAPER = {"DT_I": 2.59, "DT_W": 2.79, "MEMD_I": 2.53, "MEMD_W": 2.73}
ORDER = ("DT_I", "DT_W", "MEMD_I", "MEMD_W")


def has_oracle(v) -> bool:
    return any(c["model"] == "oracle" for c in v.cells)


def oracle_ks(v) -> list[int]:
    return sorted({c["k"] for c in v.cells if c["model"] == "oracle"})
