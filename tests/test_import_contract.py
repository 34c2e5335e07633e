"""The import contract (docs/architecture.md "Layers"): layers only point down.

Read from the source with `ast`, so it holds for every module whether or not a test imports it:
- a module imports only from its own package or from packages of a lower layer;
- the runtime layers never import torch, gaitcast.training, gaitcast.apps or the simulator;
- the layers above training (apps, cli) import it only inside functions, so `gaitcast --help` and
  every torch-free command run without the train extra;
- there is no import cycle between modules (module-level imports);
- an import inside a function defers an optional dependency and says which in a comment
  (`# deferred: ...`).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "python"

# Layer of each part of the package; a module may import its own part and lower layers only.
LAYERS: dict[str, int] = {
    "gaitcast": 0, "gaitcast.errors": 0, "gaitcast.limits": 0, "gaitcast.clock": 0, "gaitcast.realtime": 0, "gaitcast._core": 0,
    "gaitcast.ort": 1, "gaitcast.dsp": 1, "gaitcast.metrics": 1,
    "gaitcast.runtime": 2, "gaitcast.data": 2,
    "gaitcast.bundle": 3, "gaitcast.predict": 3, "gaitcast.link": 3,
    "gaitcast.online": 4, "gaitcast.evaluation": 4, "gaitcast.view": 4,
    "gaitcast.training": 5,
    "gaitcast_sim": 5,
    "gaitcast.apps": 6,
    "gaitcast.cli": 7, "gaitcast.__main__": 7,
}
RUNTIME_TOP = 4  # layers 0..4 are the runtime: they run on a board without torch or the simulator
FORBIDDEN_IN_RUNTIME = ("torch", "captum", "gaitcast.training", "gaitcast.apps", "gaitcast_sim")
# The simulator stands beside training: it may use the host's wire formats, nothing above them.
SIM_MAY_IMPORT = ("gaitcast.errors", "gaitcast.limits", "gaitcast.clock", "gaitcast.realtime", "gaitcast.link")


def part_of(module: str) -> str:
    best = ""
    for part in LAYERS:
        if (module == part or module.startswith(part + ".")) and len(part) > len(best):
            best = part
    return best


def modules() -> dict[str, Path]:
    out = {}
    for pkg in ("gaitcast", "gaitcast_sim"):
        for f in sorted((SRC / pkg).rglob("*.py")):
            rel = f.relative_to(SRC).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(mod: str, path: Path):
    """(target, lineno, at_module_level, line text) for every import in the file."""
    tree = ast.parse(path.read_text(), str(path))
    lines = path.read_text().splitlines()
    is_pkg = path.name == "__init__.py"
    known = modules()

    def visit(node, top):
        for child in ast.iter_child_nodes(node):
            here = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for a in child.names:
                    yield a.name, child.lineno, top, lines[child.lineno - 1]
            elif isinstance(child, ast.ImportFrom):
                target = _resolve(mod, is_pkg, child)
                for a in child.names:
                    sub = f"{target}.{a.name}"
                    yield (sub if sub in known else target), child.lineno, top, lines[child.lineno - 1]
            else:
                yield from visit(child, here)

    # `if TYPE_CHECKING:` blocks never run.
    for item in visit(tree, True):
        yield item


def _type_checking_lines(path: Path) -> set[int]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in ast.walk(node):
                if hasattr(sub, "lineno"):
                    out.add(sub.lineno)
    return out


def violations() -> list[str]:
    bad = []
    for mod, path in modules().items():
        src_part = part_of(mod)
        assert src_part, f"{mod} has no layer: add its package to LAYERS in {__file__}"
        layer = LAYERS[src_part]
        skip = _type_checking_lines(path)
        for target, line, top, text in imports(mod, path):
            if line in skip:
                continue
            where = f"{path.relative_to(SRC.parent)}:{line}"
            root = target.split(".")[0]
            if layer <= RUNTIME_TOP and any(target == f or target.startswith(f + ".") for f in FORBIDDEN_IN_RUNTIME):
                bad.append(f"{where}: runtime module {mod} imports {target}")
                continue
            if src_part == "gaitcast_sim" and root == "gaitcast" and not any(
                    target == a or target.startswith(a + ".") for a in SIM_MAY_IMPORT):
                bad.append(f"{where}: the simulator imports {target} (it may use only {', '.join(SIM_MAY_IMPORT)})")
                continue
            if top and layer > LAYERS["gaitcast.training"] and (
                    root in ("torch", "captum") or target == "gaitcast.training" or target.startswith("gaitcast.training.")):
                bad.append(f"{where}: {mod} imports {target} at module level; torch is the optional train extra, "
                           "so import it inside the function that needs it ('# deferred: torch (train extra)')")
                continue
            if root in ("gaitcast", "gaitcast_sim"):
                tp = part_of(target)
                # The package root may re-export lazily (its __getattr__), nothing else may point up.
                if tp and tp != src_part and LAYERS[tp] > layer and mod != "gaitcast":
                    bad.append(f"{where}: {mod} (layer {layer}) imports {target} (layer {LAYERS[tp]}): layers point down")
                    continue
            if not top and "deferred:" not in text:
                bad.append(f"{where}: import inside a function without a '# deferred: <optional dependency>' "
                           f"comment: {text.strip()}")
    return bad


def cycles() -> list[list[str]]:
    known = modules()
    graph = {m: set() for m in known}
    for mod, path in known.items():
        skip = _type_checking_lines(path)
        for target, line, top, _ in imports(mod, path):
            if top and line not in skip and target in known and target != mod:
                graph[mod].add(target)
    # Tarjan's strongly connected components.
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            # A package importing its own submodule (re-export) is not a cycle of logic.
            if len(comp) > 1 and not all(c == comp[0] or c.startswith(comp[0] + ".") or comp[0].startswith(c + ".")
                                         for c in comp):
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return out


def test_layers_point_down():
    bad = violations()
    assert not bad, "import contract broken:\n  " + "\n  ".join(bad)


def test_no_import_cycles():
    found = cycles()
    assert not found, "import cycles:\n  " + "\n  ".join(" <-> ".join(c) for c in found)


def test_the_checker_catches_a_violation(tmp_path, monkeypatch):
    """Proof that the contract can fail: a runtime module that imports training is reported."""
    fake = tmp_path / "python"
    for pkg in ("gaitcast", "gaitcast_sim"):
        (fake / pkg).mkdir(parents=True)
        (fake / pkg / "__init__.py").write_text("")
    (fake / "gaitcast" / "online").mkdir()
    (fake / "gaitcast" / "online" / "__init__.py").write_text("")
    (fake / "gaitcast" / "online" / "bad.py").write_text("import gaitcast.training.run\n")
    (fake / "gaitcast" / "online" / "lazy.py").write_text("def f():\n    from gaitcast import dsp\n")
    monkeypatch.setattr(sys.modules[__name__], "SRC", fake)
    bad = violations()
    assert any("runtime module gaitcast.online.bad imports gaitcast.training.run" in b for b in bad), bad
    assert any("lazy.py:2" in b and "deferred" in b for b in bad), bad


@pytest.mark.parametrize("mod", ["gaitcast.runtime", "gaitcast.online.session", "gaitcast.link", "gaitcast.evaluation"])
def test_runtime_modules_load_without_torch(mod):
    """Importing a runtime module in a fresh interpreter loads neither torch nor the simulator."""
    import subprocess
    code = (f"import sys, {mod}; bad = [m for m in ('torch', 'gaitcast.training', 'gaitcast_sim') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
