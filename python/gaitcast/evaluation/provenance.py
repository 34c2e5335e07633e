"""Which code computed a unit. The store's hash covers a unit's config, not the code (docs/evaluation.md),
so every finished unit records the code version it ran with, and results.json / report.md say when
one table mixes units from several versions (a changed model left behind stale units)."""
from __future__ import annotations

import functools
import subprocess
from pathlib import Path

import gaitcast

# What can change a unit's numbers: the package, the training code, the C++ kernels.
SOURCES = ("python", "training", "cpp", "pyproject.toml", "CMakeLists.txt")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """'0.1.0' for an installed package; '0.1.0+g<commit12>' in a git checkout, with '.dirty' when
    any of SOURCES has uncommitted changes (the numbers then come from code no commit holds)."""
    base = gaitcast.__version__
    root = Path(gaitcast.__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0 or not head.stdout.strip():
            return base
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
                                *SOURCES], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return base
    return f"{base}+g{head.stdout.strip()}" + (".dirty" if dirty.stdout.strip() else "")


def versions_of(statuses) -> dict:
    """{code version: number of done units}; units from before provenance was recorded count as 'unrecorded'."""
    out: dict = {}
    for st in statuses:
        if st and st.get("state") == "done":
            v = st.get("code_version") or "unrecorded"
            out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items()))
