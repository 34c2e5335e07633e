"""The installed (non-editable) package runs from the repository root (issue 14, item 5).

Python puts the current folder first on sys.path for `python -m` and `python -c`, so a top-level
folder named like an installed package would be imported instead of it: `python -m firmware_sim`
from the root once failed with "cannot import name '_firmware'". The sources now live under
python/; these tests check that nothing at the root can shadow an installed package and that the
installed files are the ones imported when the commands run from the root.
"""
from __future__ import annotations

import json
import re
import subprocess
import tomllib
from pathlib import Path

import pytest

import install_cleanroom as room

pytestmark = [pytest.mark.install, pytest.mark.slow]

REPO = room.REPO
PACKAGES = list(tomllib.loads((REPO / "pyproject.toml").read_text())
                ["tool"]["scikit-build"]["wheel"]["packages"])


def test_no_top_level_entry_is_named_like_a_package_of_the_wheel():
    assert PACKAGES, "pyproject.toml lists no wheel packages"
    clashes = [p for p in PACKAGES for entry in (p, p + ".py") if (REPO / entry).exists()]
    assert clashes == [], f"these repository-root entries shadow installed packages: {clashes}"


def test_no_top_level_folder_is_named_like_an_installed_module(clean_install):
    """Nothing the install put in the venv (gaitcast, its dependencies) has a root folder's name."""
    folders = sorted(p.name for p in REPO.iterdir() if p.is_dir() and p.name.isidentifier())
    code = ("import importlib.util, json, sys; "
            f"print(json.dumps([n for n in {folders!r} if importlib.util.find_spec(n)]))")
    r = subprocess.run([str(clean_install.python), "-I", "-c", code], env=clean_install.env,
                       cwd=clean_install.root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == [], "installed modules that a root folder would shadow"


def _site_packages(python: Path, env: dict) -> Path:
    r = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['platlib'])"],
                       env=env, capture_output=True, text=True, check=True)
    return Path(r.stdout.strip()).resolve()


def test_installed_package_is_what_runs_from_the_repository_root(clean_install):
    cwd = REPO
    site = _site_packages(clean_install.python, clean_install.env)
    code = ("import json, gaitcast, gaitcast._core, gaitcast_sim, gaitcast_sim._firmware; "
            "print(json.dumps([gaitcast.__file__, gaitcast._core.__file__, gaitcast_sim.__file__, "
            "gaitcast_sim._firmware.__file__]))")
    r = subprocess.run([str(clean_install.python), "-c", code], env=clean_install.env, cwd=cwd,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for f in json.loads(r.stdout):
        assert Path(f).resolve().is_relative_to(site), f"{f} imported from outside {site}"

    # the simulator as the demo and the benchmarks start it: `python -m gaitcast_sim`, from here
    r = subprocess.run([str(clean_install.python), "-m", "gaitcast_sim", "--help"],
                       env=clean_install.env, cwd=cwd, capture_output=True, text=True)
    assert r.returncode == 0 and "gaitcast-sim" in r.stdout, r.stderr
    # host -> simulator over a pseudo-terminal: the case that failed before the move
    r = subprocess.run([str(clean_install.python.parent / "gaitcast"), "bench", "link", "--n", "20",
                        "--cases", "uart"], env=clean_install.env, cwd=cwd, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.search(r"^uart\s+\d+\.\d+", r.stdout, re.M), r.stdout
