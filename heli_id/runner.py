"""Running one experiment end to end: load records, read upstream parameters, fit, and build
the parameter set to write (identified parameters with the upstream ones they used, and a
provenance entry). The CLI and the batch runner both call :func:`run_experiment`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from heli_id import experiments
from heli_id.errors import InputError
from heli_id.experiments.base import ExperimentResult
from heli_id.io.params import ParameterSet, clean, merge_params
from heli_id.io.records import Record, load_records


@dataclass
class Outcome:
    experiment: str
    result: ExperimentResult
    params: ParameterSet          # upstream + identified, with provenance: the -o file
    records: list[Record]
    provenance: dict[str, Any]

    def figures(self):
        """Every figure, the deferred ones (cost profiles) computed now."""
        return self.result.all_figures()

    def document(self, figures=None):
        """The report of this run (``figures``: already computed ones, to draw them once)."""
        from heli_id.report.document import from_outcome

        return from_outcome(self, figures=(lambda: figures) if figures is not None else None)


def load_all(exp, data: Sequence[str], run: str | None, sets: Mapping[str, Any]) -> list[Record]:
    recs: list[Record] = []
    for path in data:
        recs.extend(load_records(path, run=run, overrides=sets, categorical=exp.categorical,
                                 table_columns=exp.table_columns))
    return recs


def run_experiment(name: str, data: Sequence[str | os.PathLike], *,
                   params: Sequence[str | os.PathLike] = (), upstream: ParameterSet | None = None,
                   sets: Mapping[str, Any] | None = None, init: Mapping[str, float] | None = None,
                   options: Mapping[str, Any] | None = None, run: str | None = None,
                   rig: str | None = None, command: str | None = None) -> Outcome:
    exp = experiments.get(name)
    base = merge_params(params)
    if upstream is not None:
        base = base.update(upstream)
    data = [os.fspath(p) for p in data]
    if not data:
        raise InputError(f"{name}: no data file given")
    records = load_all(exp, data, run, dict(sets or {}))
    result = exp.fit(records, base, options, init)
    # a rig id is one word: "quanser-3dof (encoders: …)" names the rig quanser-3dof
    rig_ids = {r.meta["rig"].split()[0] for r in records
               if isinstance(r.meta.get("rig"), str) and r.meta["rig"].strip()}
    rig_id = rig or (sorted(rig_ids)[0] if len(rig_ids) == 1 else None) or base.rig_id
    if rig is None and len(rig_ids) > 1:
        raise InputError(f"{name}: the records are of different rigs ({', '.join(sorted(rig_ids))})")
    prov = {
        "experiment": name,
        "inputs": [{"path": r.path, "sha256": r.sha256, **({"run": r.run} if r.run else {})}
                   for r in records],
        "options": dict(result.options),
        "upstream": {k: {"value": p.value, **({"stderr": p.stderr} if p.stderr else {}),
                         "unit": p.unit} for k, p in result.upstream_used.items()},
        "diagnostics": json_safe(result.diagnostics),
    }
    if init:
        prov["init"] = dict(init)
    if sets:
        prov["set"] = {k: v for k, v in sets.items()}
    if result.warnings:
        prov["warnings"] = list(result.warnings)
    if result.notes:
        prov["notes"] = list(result.notes)
    if command:
        prov["command"] = command
    own = ParameterSet(parameters=dict(result.parameters), matrices=dict(result.matrices),
                       rig_id=rig_id, rig_kind=exp.rig_kind or base.rig_kind,
                       provenance=[clean(prov)])
    merged = ParameterSet(base.parameters, base.matrices, None, base.rig_kind,
                          base.provenance).update(own)
    merged.rig_id = rig_id or base.rig_id
    return Outcome(name, result, merged, records, prov)


def json_safe(obj: Any) -> Any:
    """Diagnostics ready for TOML and JSON: numpy to Python, non-finite floats to strings
    ("nan", "inf") so that both formats carry them."""
    obj = clean(obj)
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def json_document(outcome: Outcome) -> dict[str, Any]:
    """The ``--json`` object of ``interface.md``."""
    r = outcome.result
    return {
        "experiment": outcome.experiment,
        "parameters": {k: {"value": p.value, "stderr": p.stderr, "unit": p.unit}
                       for k, p in r.parameters.items()},
        "matrices": json_safe(r.matrices),
        "diagnostics": json_safe(r.diagnostics),
        "warnings": list(r.warnings),
        "notes": list(r.notes),
    }
