"""The experiments, one module each, grouped by rig, registered by name.

Each experiment's class declares its command name, its rig (``rig_kind``), its one-line
summary, its place in the listing and its help examples (:class:`base.Experiment`); the
registry finds the classes by reading the modules' source (literal class attributes, so
listing the experiments, ``heli-id fit --help``, imports nothing numerical). Adding an
experiment is adding its module (and, for a rig experiment, the virtual rig's generator and
the bundled data).

Layout: ``ce150/``, ``quanser/``, ``twin_rotor/`` hold each rig's experiments and their own
shared helpers (``common.py``); the experiments that fit any rig (rig ``None``) are the model
kinds' own, each ``heli_id/kinds/KIND/experiment.py`` (:mod:`heli_id.kinds`). An experiment
module imports no other rig's experiments: what rigs share lives in :mod:`heli_id.solvers`
(numbers) and :mod:`heli_id.report` (figures).
"""

from __future__ import annotations

import ast
import importlib
import re
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple


class Entry(NamedTuple):
    target: str               # "module:Class"
    rig: str | None           # rig kind, None for experiments on any rig
    summary: str              # one line for `heli-id fit --help`


RIGS = {"ce150": "Humusoft CE150 (2-DOF)", "quanser": "Quanser 3-DOF helicopter",
        "twin-rotor": "twin rotor (3-DOF)", None: "any rig"}
FOLDERS = ("ce150", "quanser", "twin_rotor")
KINDS_FOLDER = Path(__file__).resolve().parent.parent / "kinds"


def _declared(cls: ast.ClassDef) -> dict:
    """The class's literal attributes (name, rig_kind, summary, listing, examples)."""
    out = {}
    for n in cls.body:
        if isinstance(n, ast.Assign) and len(n.targets) == 1 and \
                isinstance(n.targets[0], ast.Name) and \
                n.targets[0].id in ("name", "rig_kind", "summary", "listing", "examples"):
            try:
                out[n.targets[0].id] = ast.literal_eval(n.value)
            except ValueError:
                pass
    return out


_CLASS = re.compile(r"^class\s", re.M)
_BODY_ENDS = re.compile(r"^(?:\S|    (?:async\s+)?def\s|    @)", re.M)   # dedent or a method


def class_heads(text: str) -> str:
    """A module's top-level class statements, each with its body up to its first method
    (where the literal attributes are declared): the source without the function bodies,
    which parses in a few per cent of the module's time (the registry is read at every
    start of the command)."""
    out = []
    for m in _CLASS.finditer(text):
        end = _BODY_ENDS.search(text, m.end())
        out.append(text[m.start():end.start() if end else len(text)].rstrip() + "\n    pass\n")
    return "\n".join(out)


def _classes(path: Path, full: bool) -> list:
    text = path.read_text(encoding="utf-8")
    if not full:
        try:
            return ast.parse(class_heads(text), filename=str(path)).body
        except SyntaxError:           # a head cut where it cannot be: the whole module
            pass
    return ast.parse(text, filename=str(path)).body


def discover(full: bool = False) -> dict[str, Entry]:
    """Every experiment class of the rig folders and the kinds: a class with a literal ``name``, in the
    order of the rigs, then of ``listing``, then of the name (``full``: parse the whole
    modules, not :func:`class_heads`; tests check that both agree)."""
    root = Path(__file__).resolve().parent
    modules = [(f"{__name__}.{folder}.{path.stem}", path) for folder in FOLDERS
               for path in sorted((root / folder).glob("*.py"))
               if path.name not in ("__init__.py", "common.py")]
    modules += [(f"heli_id.kinds.{path.parent.name}.experiment", path)
                for path in sorted(KINDS_FOLDER.glob("*/experiment.py"))]
    found = []
    for module, path in modules:
        for cls in _classes(path, full):
            d = _declared(cls) if isinstance(cls, ast.ClassDef) else {}
            if isinstance(d.get("name"), str):
                entry = Entry(f"{module}:{cls.name}", d.get("rig_kind"), d.get("summary", ""))
                found.append((d["name"], entry, d.get("listing", 1000), d.get("examples", {})))
    rank = {r: i for i, r in enumerate(RIGS)}
    found.sort(key=lambda f: (rank.get(f[1].rig, len(rank)), f[2], f[0]))
    EXAMPLES.clear()
    EXAMPLES.update({name: ex for name, _, _, ex in found})
    return {name: entry for name, entry, _, _ in found}


#: experiment name -> its declared help examples (read with the registry, not imported)
EXAMPLES: dict[str, dict[str, tuple[str, tuple[str, ...]]]] = {}
REGISTRY: dict[str, Entry] = discover()


def names() -> list[str]:
    return list(REGISTRY)


def summary(name: str) -> str:
    return REGISTRY[name].summary


def by_rig() -> dict[str | None, list[str]]:
    """Experiment names grouped by rig, in the order of :data:`RIGS`."""
    out: dict[str | None, list[str]] = {r: [] for r in RIGS}
    for n, e in REGISTRY.items():
        out[e.rig].append(n)
    return {r: v for r, v in out.items() if v}


def get(name: str):
    """An instance of the experiment called ``name``."""
    from heli_id.errors import InputError, suggestion

    if name not in REGISTRY:
        raise InputError(f"unknown experiment '{name}'{suggestion(name, REGISTRY)} "
                         f"(experiments: {', '.join(REGISTRY)})")
    mod, cls = REGISTRY[name].target.split(":")
    return getattr(importlib.import_module(mod), cls)()


def variants(exp) -> list[tuple[str, dict]]:
    """The experiment's default options and each single choice that differs from them:
    ``[("", defaults), ("--motor side", {...}), ...]`` (for help texts and :func:`givers`)."""
    base = exp.resolve_options({})
    out = [("", base)]
    for o in exp.all_options():
        for c in o.choices or ():
            if c != base.get(o.name):
                out.append((f"--{o.name.replace('_', '-')} {c}", {**base, o.name: c}))
    return out


@lru_cache(maxsize=1)
def givers() -> dict[str, str]:
    """Parameter key -> the command that identifies it (``fit motor-static --motor side``),
    over every experiment and its choices; the first one wins."""
    out: dict[str, str] = {}
    for name in REGISTRY:
        exp = get(name)
        for flag, opts in variants(exp):
            for k in (p.key for p in exp.gives(opts)):
                out.setdefault(k, f"fit {name}" + (f" {flag}" if flag else ""))
    return out
