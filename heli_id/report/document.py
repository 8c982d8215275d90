"""The report's own document type: what a PDF holds, independent of where it came from.

A :class:`Document` is a title, text sections for its first page, figures and tables. An
experiment's outcome becomes one through :func:`from_outcome`; commands without a fit
(``excite``, ``sampling``, ``validate``) and the batch summary build theirs directly.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from heli_id.report.figures import Figure, Table
from heli_id.report.text import (fmt, not_significant, parameter_rows,  # noqa: F401 (re-exported)
                                 no_parameters_text, parameter_status, rounded,
                                 value_text)

Section = tuple[str, list[str]]


@dataclass
class Document:
    title: str
    sections: list[Section] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    per_page: int = 3            # figures per page (2: a trace with its error plot under it)
    appendix: list[Section] = field(default_factory=list)   # text pages after the figures


def input_rows(provenance: dict[str, Any]) -> list[str]:
    return [f"{i['path']}{':' + i['run'] if i.get('run') else ''}  sha256 {i['sha256']}"
            for i in provenance.get("inputs", [])]


_ABSOLUTE = re.compile(r"(?<![\w.~])(?:[A-Za-z]:)?[/\\](?:[^\s/\\:,;()'\"]+[/\\])+"
                       r"(?=[^\s/\\:,;()'\"]+)")


def short_paths(text: str) -> str:
    """Absolute paths in a title or caption cut to their file names (the Inputs section
    keeps them whole, with their hashes)."""
    return _ABSOLUTE.sub("", text) if text else text


def titled(doc: Document) -> Document:
    """The document as drawn: no absolute paths in its title, captions, legends and table
    titles."""
    figs = [replace(f, caption=short_paths(f.caption),
                    series=[replace(s, label=short_paths(s.label)) for s in f.series])
            for f in doc.figures]
    tables = [replace(t, title=short_paths(t.title),
                      rows=[[short_paths(c) if isinstance(c, str) else c for c in row]
                            for row in t.rows]) for t in doc.tables]
    return replace(doc, title=short_paths(doc.title), figures=figs, tables=tables)


def from_outcome(outcome, title: str | None = None,
                 figures: Callable[[], list[Figure]] | None = None) -> Document:
    """The report of one experiment run (:class:`heli_id.workflows.runner.Outcome`): page 1
    (the model, the fit table, the residual tests, warnings), the figures, the appendix."""
    r = outcome.result
    facts = outcome_facts(outcome)
    files = [os.path.basename(i["path"]) for i in outcome.provenance.get("inputs", [])]
    rig = outcome.params.rig_id or ", ".join(files[:2]) + (" …" if len(files) > 2 else "") \
        or "rig not named"                 # a log of no named rig: say which log
    figs = figures() if figures is not None else r.all_figures()
    return facts_document(facts, title or f"heli-id {r.experiment} — {rig}", figs,
                          tables=list(r.tables), upstream=r.upstream_used,
                          command=outcome.provenance.get("command", ""))


def outcome_facts(outcome):
    """The :class:`heli_id.report.adapters.Facts` of one experiment run."""
    from heli_id.report.adapters import Facts

    r = outcome.result
    return Facts(experiment=r.experiment, parameters=r.parameters, matrices=r.matrices,
                 diagnostics=r.diagnostics, options=r.options, warnings=r.warnings,
                 notes=r.notes, inputs=outcome.provenance.get("inputs", []))


def facts_document(facts, title: str, figures: list[Figure] = (), *, tables=(),
                   upstream=None, command: str = "") -> Document:
    """A report from an experiment's facts (:class:`heli_id.report.adapters.Facts`)."""
    from heli_id.report.adapters import facts_summary
    from heli_id.report.appendix import appendix_sections
    from heli_id.report.summary import page_one

    up = [f"{k} = {value_text(p)}" for k, p in (upstream or {}).items()]
    appendix = appendix_sections(facts.diagnostics, options=facts.options, upstream=up,
                                 matrices=facts.matrices, tables=tables, command=command,
                                 inputs=input_rows({"inputs": facts.inputs}))
    return Document(title, page_one(facts_summary(facts)), list(figures), [],
                    appendix=appendix)


def validation_document(diagnostics, figures, warnings, notes, inputs, command: str = "",
                        per_page: int = 3) -> Document:
    """The report of ``heli-id validate``: the fit table of its records (or, in the loop, the
    fit % per model), the warnings, the figures, the rest in the appendix."""
    from heli_id.report.adapters import Facts, fit_rows
    from heli_id.report.appendix import appendix_sections
    from heli_id.report.summary import fit_table
    from heli_id.report.text import table_lines

    d = diagnostics
    if "fit_percent_by_model" in d:
        fits = table_lines(Table("", ["model", "output", "fit [%] (closed loop)"],
                                 [[m, k, f"{v:.2f}"] for m, f in d["fit_percent_by_model"].items()
                                  for k, v in f.items()]))
    else:
        rows = fit_rows(Facts(experiment="validate", parameters={}, warnings=warnings,
                              diagnostics={"validation": d.get("validation") or []}))
        fits = table_lines(fit_table(rows))
    files = [i["path"] for i in inputs]
    rest = {k: v for k, v in d.items() if k not in ("fit_percent", "rmse", "x0")}
    return Document(f"heli-id validate — {files[1] if len(files) > 1 else files[0]}",
                    [("Fit of the model (simulation; fit % as MATLAB compare defines it)", fits),
                     ("Warnings", list(warnings)), ("Notes", list(notes))],
                    list(figures), per_page=per_page,
                    appendix=appendix_sections(rest, command=command,
                                               inputs=input_rows({"inputs": inputs})))
