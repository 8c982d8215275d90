"""Checks of a batch manifest and of what a batch will write, made before anything is run or
written: the manifest's keys and rig kind (a misspelt key is refused, never ignored), and no
output of the batch naming an input of one of its runs.
"""

from __future__ import annotations

import os
from typing import Any, Iterator

from heli_id import experiments
from heli_id.errors import InputError

# table -> the keys it takes ("" is the top level)
KEYS = {"": ("rig", "run"), "[rig]": ("id", "kind"),
        "[[run]]": ("name", "experiment", "data", "options", "set", "run")}


RIG_FILES = ("params.toml", "report.pdf")         # the batch's own files in a rig's folder


def rig_kinds() -> list[str]:
    """The rig kinds the experiments are declared for."""
    return sorted({e.rig for e in experiments.REGISTRY.values() if e.rig})


def _refuse_unknown(table: Any, where: str, path: str) -> None:
    if not isinstance(table, dict):
        return
    known = KEYS[where]
    for key in table:
        if key not in known:
            place = f"{where} " if where else "the top level: "
            raise InputError(f"{path}: {place}unknown key {key!r} (known keys: "
                             f"{', '.join(known)})")


def check_keys(doc: dict, path: str) -> None:
    """Every key of the manifest known, and the rig's kind one of the rig kinds where a run's
    experiment is a rig's own (the general methods, tf, arx, ss, greybox, … fit any rig: a
    lab's other rig, of a kind heli-id has no model of, is batched with them): one line
    naming the manifest, the table (the run by its number) and the key."""
    _refuse_unknown(doc, "", path)
    rig = doc.get("rig")
    _refuse_unknown(rig, "[rig]", path)
    runs = doc.get("run")
    if isinstance(rig, dict) and "kind" in rig and rig["kind"] not in rig_kinds():
        own = sorted({str(r.get("experiment")) for r in (runs if isinstance(runs, list) else [])
                      if isinstance(r, dict) and r.get("experiment") in experiments.REGISTRY
                      and experiments.REGISTRY[r["experiment"]].rig})
        if own:
            raise InputError(f"{path}: [rig] kind = {rig['kind']!r} is not a rig kind (kinds: "
                             f"{', '.join(rig_kinds())}), which {', '.join(own)} "
                             f"{'is' if len(own) == 1 else 'are'} an experiment of")
    for i, r in enumerate(runs if isinstance(runs, list) else []):
        _refuse_unknown(r, "[[run]]", f"{path}: run {i + 1}")


def option_files(run) -> Iterator[tuple[str, str, bool]]:
    """The files a run's options name, as (option, path, executed): ``executed`` for a model
    file (``Option.file``) the run will run."""
    from heli_id.models.modelfile import is_path

    for o in experiments.get(run.experiment).all_options():
        v = run.options.get(o.name)
        for p in v if isinstance(v, list) else [v]:
            if isinstance(p, str) and (o.path or (o.file and is_path(p))):
                yield o.name, p, bool(o.file)


def check_inputs(manifests: list, out: str) -> None:
    """No input of any run (its data, the files its options name) is a file the batch writes
    (links resolved): ``summary.csv``, ``comparison.pdf`` in ``out``, a rig's ``params.toml``
    and ``report.pdf`` (each with its key file), anything in a rig's ``runs/``. One line naming
    the manifest, the run and the file; nothing is written."""
    from heli_id.workflows.batch import RESERVED
    from heli_id.workflows.batch.reports import key_file

    root = os.path.realpath(out)
    rigs = [os.path.join(root, m.rig_id) for m in manifests]
    named = [(root, f) for f in RESERVED] + [(d, f) for d in rigs for f in RIG_FILES]
    written = {p for d, f in named for p in (os.path.join(d, f), key_file(os.path.join(d, f)))}
    runs = [os.path.join(d, "runs") for d in rigs]
    for man in manifests:
        for r in man.runs:
            for what, p in [("data", d) for d in r.data] + \
                           [(o, p) for o, p, _ in option_files(r)]:
                real = os.path.realpath(p)
                if real in written or any(os.path.commonpath([d, real]) == d for d in runs):
                    raise InputError(f"{man.path}: run {r.name}: {what} {p} is a file this "
                                     f"batch writes in {out}: it would be overwritten (copy it "
                                     "elsewhere first; nothing was written)")
