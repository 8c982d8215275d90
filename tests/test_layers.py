"""The layers the folder tree shows (issue 26), kept by tests: which layer may import which
(function-local imports counted), no import cycle between modules, no attribute access to
another module's private names, and a top level of entry points only."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import heli_id

PACKAGE = Path(heli_id.__file__).resolve().parent

# a layer may import only those below it (and itself); heli_id.errors, heli_id.constants
# and the package root are below everything
LAYERS = {
    "io": set(),
    "report": {"io"},                  # report.figures: figures and tables as plain data
    "models": {"io", "report"},
    "solvers": {"io", "models", "report"},
    "simulation": {"io", "models", "solvers", "report"},
    "virtual": {"io", "models", "simulation"},
    "experiments": {"io", "models", "solvers", "simulation", "report"},
    "kinds": {"io", "models", "solvers", "simulation", "virtual", "report", "experiments"},
    "workflows": {"io", "models", "solvers", "kinds", "simulation", "report", "experiments",
                  "virtual"},
    "api": {"io", "models", "solvers", "kinds", "simulation", "report", "experiments",
            "workflows"},
    "cli": {"io", "models", "solvers", "kinds", "simulation", "report", "experiments",
            "virtual", "workflows", "api"},
}
BASE = {"errors", "constants", "__init__", "__main__", ""}
TOP_LEVEL = {"__init__.py", "__main__.py", "errors.py", "constants.py", "api.py"}


def _modules():
    for p in sorted(PACKAGE.rglob("*.py")):
        rel = p.relative_to(PACKAGE.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        yield ".".join(parts), p, ast.parse(p.read_text(encoding="utf-8"))


MODULES = {m: (p, t) for m, p, t in _modules()}


def _target(module: str, name: str | None = None) -> str | None:
    """The heli_id module an import names (a module imported from a package, or the
    module holding the imported name)."""
    if name and f"{module}.{name}" in MODULES:
        return f"{module}.{name}"
    while module and module not in MODULES:
        module = module.rpartition(".")[0]
    return module or None


def _edges(module: str, tree) -> set[str]:
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and n.level == 0 and (n.module or "").startswith(
                "heli_id"):
            out |= {_target(n.module, a.name) for a in n.names}
        elif isinstance(n, ast.Import):
            out |= {_target(a.name) for a in n.names if a.name.startswith("heli_id")}
    # a module's own package (its __init__) is imported by Python anyway
    return {t for t in out if t and t != module and not module.startswith(t + ".")}


GRAPH = {m: _edges(m, t) for m, (p, t) in MODULES.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_layers_import_only_downwards():
    bad = []
    for m, targets in GRAPH.items():
        lay = _layer(m)
        if lay in BASE or lay not in LAYERS:
            continue
        for t in targets:
            tl = _layer(t)
            if tl != lay and tl not in BASE and tl not in LAYERS[lay]:
                bad.append(f"{m} imports {t} ({lay} -> {tl})")
    assert not bad, "\n".join(sorted(bad))


def test_every_module_is_in_a_layer():
    assert {p.name for p in PACKAGE.glob("*.py")} <= TOP_LEVEL
    unknown = {_layer(m) for m in MODULES} - set(LAYERS) - BASE
    assert not unknown, unknown


def test_no_import_cycle():
    """Tarjan's strongly connected components of the module graph, function-local
    imports counted."""
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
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
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, cycles


def _module_aliases(tree) -> set[str]:
    """Local names bound to heli_id modules (import heli_id.x as y, from heli_id.p import m)."""
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out |= {a.asname or a.name.split(".")[0] for a in n.names
                    if a.name.startswith("heli_id")}
        elif isinstance(n, ast.ImportFrom) and (n.module or "").startswith("heli_id"):
            out |= {a.asname or a.name for a in n.names if f"{n.module}.{a.name}" in MODULES}
    return out


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_access_to_another_modules_private_names(module):
    path, tree = MODULES[module]
    mods = _module_aliases(tree)
    bad = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute) and n.attr.startswith("_") and \
                not n.attr.startswith("__"):
            base = n.value
            if isinstance(base, ast.Name) and base.id in mods:
                bad.append(f"line {n.lineno}: {base.id}.{n.attr}")
            # another object's private attribute reached through one of ours
            # (self.eng._numeric_pieces); self._x and cls._x are the object's own
            elif isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name) and \
                    base.value.id in ("self", "cls"):
                bad.append(f"line {n.lineno}: self.{base.attr}.{n.attr}")
    assert not bad, f"{path.relative_to(PACKAGE.parent)}: " + "; ".join(bad)
