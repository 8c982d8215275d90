"""The layout keeps the architecture visible: one registry, rigs kept apart, short functions,
click and matplotlib only where they belong."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from heli_id import experiments

PACKAGE = Path(experiments.__file__).resolve().parent.parent
RIG_FOLDERS = {"ce150": "ce150", "quanser": "quanser", "twin-rotor": "twin_rotor"}


def _modules(folder: Path):
    for p in sorted(folder.rglob("*.py")):
        yield p, ast.parse(p.read_text(encoding="utf-8"), filename=str(p))


def _imports(tree) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_the_registry_read_from_class_heads_is_the_whole_modules():
    """The registry parses only the classes' heads (:func:`experiments.class_heads`): the same
    entries and examples as parsing every module whole, and not one module left to the
    whole-module fallback."""
    full = experiments.discover(full=True)
    full_examples = dict(experiments.EXAMPLES)
    assert experiments.discover() == full == experiments.REGISTRY
    assert experiments.EXAMPLES == full_examples
    for p in sorted(PACKAGE.joinpath("experiments").rglob("*.py")) + \
            sorted(PACKAGE.joinpath("kinds").glob("*/experiment.py")):
        ast.parse(experiments.class_heads(p.read_text(encoding="utf-8")), filename=str(p))


@pytest.mark.parametrize("name", experiments.names())
def test_every_registry_entry_loads_and_agrees(name):
    entry = experiments.REGISTRY[name]
    exp = experiments.get(name)
    assert exp.name == name
    assert exp.rig_kind == entry.rig
    assert exp.summary == entry.summary and entry.summary
    # the module sits in its rig's folder, or (a fit of any rig) is its model kind's
    # experiment: heli_id/kinds/KIND/experiment.py
    mod = type(exp).__module__.split(".")
    if entry.rig is None:
        assert mod[1] == "kinds" and mod[3] == "experiment", mod
    else:
        assert mod[1] == "experiments" and mod[2] == RIG_FOLDERS[entry.rig], mod
    # name, rig, summary and examples are declared once, on the class: the registry reads
    # them from its source (without importing it), and they agree with the imported class
    assert type(exp).__dict__["summary"] == entry.summary
    assert experiments.EXAMPLES[name] == type(exp).examples and type(exp).examples


def test_experiments_import_no_other_rigs_experiments():
    root = PACKAGE / "experiments"
    for folder in RIG_FOLDERS.values():
        others = {f"heli_id.experiments.{f}" for f in RIG_FOLDERS.values() if f != folder}
        for path, tree in _modules(root / folder):
            bad = [m for m in _imports(tree) if any(m == o or m.startswith(o + ".")
                                                     for o in others)]
            assert not bad, f"{path.relative_to(PACKAGE)} imports {bad}"


def test_no_function_over_80_lines():
    long = []
    for path, tree in _modules(PACKAGE):
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({n})")
    assert not long, long


def test_click_only_in_cli_and_matplotlib_only_in_report():
    for path, tree in _modules(PACKAGE):
        rel = path.relative_to(PACKAGE).parts
        mods = _imports(tree)
        if rel[0] != "cli":
            assert not any(m == "click" or m.startswith("click.") for m in mods), path
        if rel[0] != "report":
            assert not any(m.startswith("matplotlib") for m in mods), path


def test_no_private_names_imported_across_modules():
    for path, tree in _modules(PACKAGE):
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("heli_id"):
                private = [a.name for a in node.names
                           if a.name.startswith("_") and not a.name.startswith("__")]
                assert not private, f"{path.relative_to(PACKAGE)} imports {private}"


def test_model_layer_names_no_command_line_flags():
    for path, _ in _modules(PACKAGE / "models"):
        text = path.read_text(encoding="utf-8")
        for flag in ("--elev", "--u1", "--typical", "--params", "--set", "--init"):
            assert flag not in text, f"{path.name} names {flag}"
