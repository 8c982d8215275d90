"""The report's own document type: what a PDF holds, independent of where it came from.

A :class:`Document` is a title, text sections for its first page, figures and tables. An
experiment's outcome becomes one through :func:`from_outcome`; commands without a fit
(``excite``, ``sampling``, ``validate``) and the batch summary build theirs directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

from heli_id.report.figures import Figure, Table

Section = tuple[str, list[str]]


@dataclass
class Document:
    title: str
    sections: list[Section] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)


def fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.6g}"
    return str(v)


def parameter_rows(parameters) -> list[str]:
    rows = [f"{'parameter':<12} {'value':>14} {'std. error':>12} {'rel.':>8}  unit"]
    for k, p in parameters.items():
        se = "" if p.stderr is None else f"{p.stderr:.4g}"
        rel = "" if not p.stderr or p.value == 0 else f"{100 * p.stderr / abs(p.value):.2f} %"
        rows.append(f"{k:<12} {p.value:>14.6g} {se:>12} {rel:>8}  {p.unit}")
    return rows


def diagnostic_rows(diagnostics: dict[str, Any]) -> list[str]:
    diag = []
    for k, v in diagnostics.items():
        if isinstance(v, (int, float, str, bool)):
            diag.append(f"{k} = {fmt(v)}")
        elif isinstance(v, dict) and all(isinstance(x, (int, float, str, bool)) for x in v.values()):
            diag.append(f"{k}: " + ", ".join(f"{a} = {fmt(b)}" for a, b in v.items()))
    corr = diagnostics.get("correlation")
    if isinstance(corr, dict) and len(corr.get("names", [])) > 1:
        names = corr["names"]
        diag.append("correlation: " + "; ".join(
            f"{names[i]}~{names[j]} {corr['matrix'][i][j]:+.3f}"
            for i in range(len(names)) for j in range(i + 1, len(names))))
    return diag


def input_rows(provenance: dict[str, Any]) -> list[str]:
    return [f"{i['path']}{':' + i['run'] if i.get('run') else ''}  sha256 {i['sha256']}"
            for i in provenance.get("inputs", [])]


def from_outcome(outcome, title: str | None = None,
                 figures: Callable[[], list[Figure]] | None = None) -> Document:
    """The report of one experiment run (:class:`heli_id.runner.Outcome`)."""
    r = outcome.result
    rig = outcome.params.rig_id or "rig not named"
    up = [f"{k} = {p.value:.6g} ± {p.stderr or 0:.3g} {p.unit}" for k, p in r.upstream_used.items()]
    opts = [", ".join(f"{k} = {v}" for k, v in r.options.items())] if r.options else []
    cmd = [outcome.provenance["command"]] if outcome.provenance.get("command") else []
    sections = [("Parameters", parameter_rows(r.parameters)), ("Upstream parameters used", up),
                ("Diagnostics", diagnostic_rows(r.diagnostics)), ("Warnings", list(r.warnings)),
                ("Notes", list(r.notes)), ("Options", opts),
                ("Inputs", input_rows(outcome.provenance)), ("Reproduce with", cmd)]
    figs = figures() if figures is not None else r.all_figures()
    return Document(title or f"heli-id {r.experiment} — {rig}", sections, figs, list(r.tables))
