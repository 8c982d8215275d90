"""Running one experiment end to end: load records, read upstream parameters, fit, and build
the parameter set to write (identified parameters with the upstream ones they used, and a
provenance entry). The CLI and the batch runner both call :func:`run_experiment`.
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any, Mapping, Sequence

from heli_id import experiments
from heli_id.errors import InputError
from heli_id.experiments.outcome import ExperimentResult, Outcome  # noqa: F401 (re-exported)
from heli_id.io.params import ParameterSet, clean, merge_params
from heli_id.io.plain import json_safe  # noqa: F401 (re-exported)
from heli_id.io.record import Record
from heli_id.io.load import load_records


Runs = Sequence[str] | str | None


def load_all(exp, data: Sequence[str], run: Runs, sets: Mapping[str, Any],
             columns=None, var: str | None = None) -> list[Record]:
    recs: list[Record] = []
    for path in data:
        recs.extend(load_records(path, run=run, overrides=sets, categorical=exp.categorical,
                                 table_columns=exp.table_columns, columns=columns, var=var))
    return recs


def refuse_overwriting(outputs: Sequence[str | os.PathLike | None],
                       inputs: Sequence[str | os.PathLike]) -> None:
    """An output path (``-o``, ``--report``) that names an input file would destroy it; the
    other checks of every output (:func:`heli_id.io.atomic.check_outputs`) come with it."""
    from heli_id.io.atomic import check_outputs

    check_outputs(outputs, inputs)


def check_rigs(name: str, exp, base: ParameterSet, params: Sequence, records,
               rig: str | None = None) -> list[str]:
    """Refuse parameter files of another rig kind, and data of another rig than the parameter
    files; warnings where a file names no rig to check, or where the rig given (``--rig``, a
    batch manifest) overrides the one the data name."""
    warns = []
    if exp.rig_kind and base.rig_kind and base.rig_kind != exp.rig_kind:
        src = ", ".join(os.fspath(p) for p in params) or "the upstream parameters"
        raise InputError(f"{src}: parameters of a {base.rig_kind} rig, but {name} is a "
                         f"{exp.rig_kind} experiment")
    if exp.rig_kind and params and not base.rig_kind and base.parameters:
        warns.append(f"{', '.join(os.fspath(p) for p in params)} names no rig kind: cannot "
                     f"check that it holds {exp.rig_kind} parameters")
    rig_ids = record_rigs(records)
    if len(rig_ids) > 1 and rig is None:
        raise InputError(f"{name}: the records are of different rigs ({', '.join(sorted(rig_ids))})")
    named = rig or base.rig_id
    if rig_ids and named and named not in rig_ids:
        msg = (f"{records[0].label}: data of rig '{sorted(rig_ids)[0]}', but the parameter files "
               f"are of rig '{base.rig_id}'")
        if rig is None:
            raise InputError(msg)
        warns.append(f"{records[0].label} names rig '{sorted(rig_ids)[0]}': taken as rig "
                     f"'{rig}' as given")
    return warns


def record_rigs(records) -> set[str]:
    """Rig ids the records name (metadata ``rig``: its first word)."""
    out = set()
    for r in records:
        v = r.meta_value("rig")
        if isinstance(v, str) and v.strip():
            out.add(v.split()[0])
    return out


def check_sets_read(sets: Mapping[str, Any], records, name: str) -> None:
    """A --set key that no part of the experiment read is a mistake, not something to ignore."""
    read = set().union(*(r.reads for r in records)) if records else set()
    unread = [k for k in sets if k not in read and k != "rig"]
    if unread:
        key = unread[0]
        why = (f" (the data have a column '{key}', which is used instead)"
               if any(key in r.columns for r in records) else "")
        raise InputError(f"--set {key}: {name} reads no metadata '{key}' from these records"
                         f"{why}; it read: {', '.join(sorted(read)) or 'none'}; nothing was "
                         "written")


def _provenance(name, records, attached, result, sets, init, command) -> dict[str, Any]:
    def entry(r, role=None):
        return {"path": r.path, "sha256": r.sha256, **({"run": r.run} if r.run else {}),
                **({"role": role} if role else {})}
    prov = {
        "experiment": name,
        "inputs": [entry(r) for r in records] + [entry(r, role) for role, rs in attached.items()
                                                  for r in rs],
        "options": dict(result.options),
        "upstream": {k: {"value": p.value, **({"stderr": p.stderr} if p.stderr else {}),
                         "unit": p.unit} for k, p in result.upstream_used.items()},
        "diagnostics": clean(result.diagnostics),     # TOML floats: inf, nan kept as such
    }
    for key, value in (("init", dict(init or {})), ("set", dict(sets or {})),
                       ("matrices", sorted(result.matrices)),     # the ones this fit wrote
                       ("warnings", list(result.warnings)), ("notes", list(result.notes)),
                       ("command", command)):
        if value:
            prov[key] = value
    return prov


def run_experiment(name: str, data: Sequence[str | os.PathLike], *,
                   params: Sequence[str | os.PathLike] = (), upstream: ParameterSet | None = None,
                   sets: Mapping[str, Any] | None = None, init: Mapping[str, float] | None = None,
                   options: Mapping[str, Any] | None = None, run: Runs = None,
                   rig: str | None = None, command: str | None = None,
                   outputs: Sequence[str | os.PathLike | None] = (), columns=None,
                   var: str | None = None) -> Outcome:
    """Load, check and fit; ``outputs`` are the paths the caller will write (refused when
    they name an input); ``columns``/``var`` name the columns of MATLAB logs."""
    exp = experiments.get(name)
    base = merge_params(params)
    if upstream is not None:
        base = base.update(upstream)
    data = [os.fspath(p) for p in data]
    if not data:
        raise InputError(f"{name}: no data file given")
    sets = dict(sets or {})
    paths = {k: v if isinstance(v, list) else [v] for k, v in exp.path_options(options).items()}
    inputs = (data + [os.fspath(p) for p in params] + [p for ps in paths.values() for p in ps]
              + [p for p in exp.file_options(options).values() if os.path.isfile(p)])
    refuse_overwriting(outputs, inputs)
    records = load_all(exp, data, run, sets, columns, var)
    attached = {k: load_all(exp, ps, run, sets, columns, var) for k, ps in paths.items()}
    warns = check_rigs(name, exp, base, params, records, rig)
    result = exp.fit(records, base, options, init, attached)
    check_sets_read(sets, records + [r for rs in attached.values() for r in rs], name)
    if warns:
        result = replace(result, warnings=warns + list(result.warnings))
    rig_ids = record_rigs(records)
    rig_id = rig or (sorted(rig_ids)[0] if rig_ids else None) or base.rig_id
    prov = _provenance(name, records, attached, result, sets, init, command)
    if getattr(exp, "model_kind", None):           # the kind recorded, never guessed
        prov = {"experiment": name, "kind": exp.model_kind, **prov}
    own = ParameterSet(parameters=dict(result.parameters), matrices=dict(result.matrices),
                       rig_id=rig_id, rig_kind=exp.rig_kind or base.rig_kind,
                       provenance=[clean(prov)])
    kind = model_kind(name, exp)
    if kind is not None:
        base = rig_part(base, result)
    merged = ParameterSet(base.parameters, base.matrices, None, base.rig_kind,
                          base.provenance).update(own)
    merged.rig_id = rig_id or base.rig_id
    merged.model_kind = kind
    return Outcome(name, result, merged, records, prov, inputs)


def rig_part(base: ParameterSet, result) -> ParameterSet:
    """What a model fit's -o file carries of its --params: the rig's values (a rig
    experiment's, a truth file's, its matrices) and whatever the fit used, never another
    model fit's parameters or the matrices its provenance names (fit tf --params hw.toml
    kept the hw's maps beside the tf's own num/den, which had overwritten the hw's: a file of
    neither model)."""
    from heli_id import kinds

    models = set(kinds.fitted_kinds())
    used = set(result.upstream_used)
    params = {k: p for k, p in base.parameters.items()
              if k in used or p.experiment not in models}
    fits = [p for p in base.provenance if str(p.get("experiment")) in models]
    theirs = {str(m) for p in fits for m in p.get("matrices") or ()}
    if any("matrices" not in p for p in fits):     # a file written before fits named them:
        theirs = set()                             # every matrix kept, as then
    return ParameterSet(params, {k: m for k, m in base.matrices.items() if k not in theirs},
                        base.rig_id, base.rig_kind, base.provenance, base.sources)


def model_kind(name: str, exp) -> str | None:
    """The model kind a fit's -o file is the file of (tf, arx, ss, hw, greybox: whatever
    upstream rig parameters it carries), None for a rig experiment's."""
    from heli_id import kinds

    kind = getattr(exp, "model_kind", None) or name
    return kind if kind in kinds.fitted_kinds() else None


def json_document(outcome: Outcome) -> dict[str, Any]:
    """The ``--json`` object of ``interface.md``."""
    r = outcome.result
    return {
        "experiment": outcome.experiment,
        "parameters": {k: {"value": p.value, "stderr": json_safe(p.stderr), "unit": p.unit}
                       for k, p in r.parameters.items()},
        "matrices": json_safe(r.matrices),
        "diagnostics": json_safe(r.diagnostics),
        "warnings": list(r.warnings),
        "notes": list(r.notes),
    }
