"""Page 1 of a report, and the terminal summary: the model first, then one fit table, the
residual tests in words, the warnings.

Built from plain values (the anchors: MATLAB's ``present(sys)`` and ``compare``, statsmodels'
``summary()``, lmfit's ``fit_report``):

- :class:`ModelText`: the model as a textbook writes it (a transfer function with its
  coefficients ± errors and its delay, a state-space model's poles and static gains, a
  grey-box model's parameters with units, a rig's parameter table), as lines and tables;
- :class:`FitRow`: one record the model was fitted to or validated on, with its window,
  initial-state rule, fit %, RMSE with its unit, and whether the carry-over warning fired;
- :class:`Verdict`: one residual test said in words, with what it means for the published
  standard errors.

:func:`page_one` renders a :class:`Summary` as the report's first-page sections,
:func:`terminal_lines` as the lines a fit prints. What fills them from today's diagnostics
lives in :mod:`heli_id.report.adapters`, one function per model kind.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Mapping, Sequence

from heli_id.report.figures import Table
from heli_id.report.text import table_lines

Section = tuple[str, list[str]]


@dataclass(frozen=True, kw_only=True)
class FitRow:
    """One record of the fit table. ``fit_percent``, ``rmse`` and ``rmse_unit`` are keyed by
    output ('' for a one-output model); ``rmse`` may lack an output (not recorded);
    ``carry_over_warning`` is None for an estimation record, else a bool or keyed by output
    (the outputs the warning names); ``kind``: what the fit % is of."""

    record: str
    role: str                                    # estimation | validation
    window: tuple[float, float] | None           # [s]; None: the whole record
    x0_rule: str
    fit_percent: Mapping[str, float]
    rmse: Mapping[str, float] = field(default_factory=dict)
    rmse_unit: Mapping[str, str] = field(default_factory=dict)
    carry_over_warning: bool | Mapping[str, bool] | None = None
    kind: str = "simulation"


@dataclass(frozen=True, kw_only=True)
class ModelText:
    """The model as written in a textbook: a heading, lines (an equation), the parameter
    table's lines and other tables (poles, gains)."""

    heading: str
    lines: Sequence[str] = ()
    parameters: Sequence[str] = ()
    tables: Sequence[Table] = ()


@dataclass(frozen=True, kw_only=True)
class Verdict:
    """One residual test in words: ``subject`` (the output), ``test`` (what was tested),
    ``passed``, and ``text`` (the verdict and what it means for the published errors)."""

    subject: str
    test: str
    passed: bool
    text: str


@dataclass(frozen=True, kw_only=True)
class Summary:
    model: ModelText
    fits: Sequence[FitRow] = ()
    verdicts: Sequence[Verdict] = ()
    warnings: Sequence[str] = ()
    notes: Sequence[str] = ()


def window_text(w: tuple[float, float] | None) -> str:
    if w is None:
        return "whole record"
    a, b = (None if x is None or not math.isfinite(x) else f"{x:.6g}" for x in w)
    if a and b:
        return f"{a} – {b} s"
    return f"{a + ' s' if a else 'start'} – {b + ' s' if b else 'end'}"


def _number(v: float | None, spec: str) -> str:
    if v is None:
        return "—"
    return f"{v:{spec}}" if math.isfinite(v) else str(v)


def fit_table(rows: Sequence[FitRow]) -> Table:
    """The fit table: one row per record and output (estimation records first)."""
    outs = [o for r in rows for o in r.fit_percent]
    named = any(outs)
    kinds = len({r.kind for r in rows}) > 1
    cols = (["record", "role"] + (["output"] if named else [])
            + ["window", "x0"] + (["fit of"] if kinds else [])
            + ["fit [%]", "RMSE", "carry-over warning"])
    body = []
    for r in rows:
        for o, fp in r.fit_percent.items():
            unit = r.rmse_unit.get(o) or r.rmse_unit.get("", "")
            rm = _number(r.rmse.get(o), ".4g")
            said = r.carry_over_warning
            if isinstance(said, Mapping):
                said = said.get(o)
            warn = "" if said is None else ("yes" if said else "no")
            body.append([os.path.basename(r.record), r.role] + ([o] if named else [])
                        + [window_text(r.window), r.x0_rule] + ([r.kind] if kinds else [])
                        + [_number(fp, ".2f"), f"{rm} {unit}".rstrip() if rm != "—" else rm,
                           warn])
    keep = [i for i, c in enumerate(cols) if i < 2 or any(r[i] not in ("", "—") for r in body)]
    return Table("Fit", [cols[i] for i in keep], [[r[i] for i in keep] for r in body])


def verdict_lines(verdicts: Sequence[Verdict]) -> list[str]:
    return [f"{v.subject + ': ' if v.subject else ''}{v.text}" for v in verdicts]


def page_one(s: Summary) -> list[Section]:
    """The first page's sections: the model, the fit table, the residual tests, warnings
    and notes."""
    model = list(s.model.lines) + ([""] if s.model.lines and s.model.parameters else []) \
        + list(s.model.parameters)
    for t in s.model.tables:
        model += ([""] if model else []) + ([t.title] if t.title else []) + table_lines(t)
    out: list[Section] = [(s.model.heading, model)]
    if s.fits:
        kinds = {r.kind for r in s.fits}
        out.append((f"Fit ({kinds.pop() + '; ' if len(kinds) == 1 else ''}fit % as MATLAB "
                    "compare defines it)", table_lines(fit_table(s.fits))))
    out += [("Residual tests", verdict_lines(s.verdicts)), ("Warnings", list(s.warnings)),
            ("Notes", list(s.notes))]
    return out


def terminal_lines(s: Summary, indent: str = "  ") -> tuple[list[str], list[str]]:
    """The terminal's model and verdict lines: the model as written (its parameters the
    command prints itself, one a line), its tables, the residual tests in words (the fit
    lines and the warnings the command prints around them)."""
    out = [indent + ln for ln in s.model.lines]
    for t in s.model.tables:
        out += [indent + ln for ln in ([t.title] if t.title else []) + table_lines(t)]
    return out, [f"{indent}residual test: {ln}" for ln in verdict_lines(s.verdicts)]


def by_output(v, outputs: Sequence[str] = ()) -> dict[str, float]:
    """A number or an object keyed by output as ``{output: number}`` (one number: keyed by
    the only output named, else '')."""
    if isinstance(v, Mapping):
        return {str(k): float(x) for k, x in v.items() if isinstance(x, (int, float))}
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return {outputs[0] if len(outputs) == 1 else "": float(v)}
    return {}
