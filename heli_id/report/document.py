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

Section = tuple[str, list[str]]


@dataclass
class Document:
    title: str
    sections: list[Section] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    per_page: int = 3            # figures per page (2: a trace with its error plot under it)


def fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.6g}"
    return str(v)


def parameter_status(p) -> str:
    """"held fixed" for a parameter the fit did not move, "not identifiable" for one whose
    standard error is infinite (a null direction: the warnings name it), else ""."""
    if p.experiment.endswith("(fixed)"):
        return "held fixed"
    if p.stderr is not None and not math.isfinite(p.stderr):
        return "not identifiable (see the warnings)"
    return ""


def not_significant(p) -> bool:
    """A fitted value whose standard error exceeds it: its sign is not determined."""
    return (p.stderr is not None and math.isfinite(p.stderr) and p.stderr > abs(p.value)
            and not p.experiment.endswith("(fixed)"))


def rounded(value: float, stderr: float | None, minus: str = "\u2212") -> str:
    """``(−3.2 ± 9.5)e-06``, ``0.0368 ± 0.0019``: the error to two significant digits, the
    value to the same decimal (a common exponent when the larger of the two is below 1e-4 or
    from 1e5 up); without a finite, non-zero error the value to six digits."""
    def sign(text):
        return text.replace("-", minus, 1) if text.startswith("-") else text
    if stderr is None or not math.isfinite(stderr) or stderr <= 0 or not math.isfinite(value):
        return sign(f"{value:.6g}")
    top = max(abs(value), stderr)
    e_top = math.floor(math.log10(top))
    e_err = math.floor(math.log10(stderr))
    if float(f"{stderr:.1e}") >= 10 ** (e_err + 1):        # 9.96 → 10: one more digit up
        e_err += 1
    if -4 <= e_top < 5:
        dec = max(0, 1 - e_err)
        return f"{sign(f'{value:.{dec}f}')} ± {stderr:.{dec}f}"
    scale = 10.0 ** e_top
    dec = max(0, e_top - e_err + 1)
    return f"({sign(f'{value / scale:.{dec}f}')} ± {stderr / scale:.{dec}f})e{e_top:+03d}"


def value_text(p, unit: bool = True, minus: str = "\u2212") -> str:
    """``0.0363 ± 0.0053 N*m``: a parameter in one line, rounded to its standard error (an
    infinite one said as not identifiable, not as ± inf; one larger than the value said as not
    significant)."""
    finite = p.stderr is not None and math.isfinite(p.stderr)
    text = rounded(p.value, p.stderr if finite else None, minus)
    if p.stderr is not None and not finite:
        text += " (not identifiable)"
    u = f" {p.unit}" if unit and p.unit not in ("", "1") else ""
    return text + u + (" (not significant)" if not_significant(p) else "")


def parameter_rows(parameters) -> list[str]:
    """The parameter table: values rounded to their errors (the files keep full precision)."""
    if not parameters:
        return []
    w = max([12] + [len(k) for k in parameters])
    texts = {k: rounded(p.value, p.stderr if p.stderr is not None and math.isfinite(p.stderr)
                        else None) for k, p in parameters.items()}
    v = max([16] + [len(t) for t in texts.values()])
    rows = [f"{'parameter':<{w}} {'value ± std. error':<{v}} {'rel.':>8}  unit"]
    for k, p in parameters.items():
        status = parameter_status(p) or ("not significant" if not_significant(p) else "")
        finite = p.stderr is not None and math.isfinite(p.stderr)
        rel = "" if not finite or not p.stderr or p.value == 0 else \
            f"{100 * p.stderr / abs(p.value):.2g} %"
        rows.append(f"{k:<{w}} {texts[k]:<{v}} {rel:>8}  {p.unit or ''}"
                    + (f"   {status}" if status else ""))
    return rows


SCALAR = (int, float, str, bool)


def nuisance(name: str) -> bool:
    """Initial states and other per-record nuisance parameters (``x0.elev[1]``)."""
    return name.startswith("x0.") or name.startswith("node")


def _scalar_list(v) -> bool:
    return isinstance(v, list) and 0 < len(v) <= 12 and all(isinstance(x, SCALAR) for x in v)


def diagnostic_rows(diagnostics: dict[str, Any], prefix: str = "", depth: int = 2) -> list[str]:
    """The diagnostics as lines: scalars, small tables and lists, 95 % intervals and the
    correlations of the physical parameters (initial states left out but for the strongest
    one); blocks per axis, output or method (dicts of such things) under their name, to
    ``depth`` levels, each block headed once by its name and indented (``prefix``) under it.
    Long lists and lists of tables stay in the parameter file."""
    diag, nested, scalars = [], [], []
    for k, v in diagnostics.items():
        if k in ("correlation", "ci95"):
            continue
        if isinstance(v, SCALAR):
            scalars.append(f"{k} = {fmt(v)}")
        elif _scalar_list(v):
            diag.append(f"{prefix}{k}: " + ", ".join(fmt(x) for x in v))
        elif isinstance(v, dict) and v and all(isinstance(x, SCALAR) for x in v.values()):
            diag.append(f"{prefix}{k}: " + ", ".join(f"{a} = {fmt(b)}" for a, b in v.items()))
        elif isinstance(v, dict) and v and depth > 0:
            nested.append((k, v))
    diag[:0] = packed(scalars, prefix)
    ci = diagnostics.get("ci95")
    if isinstance(ci, dict):
        rows = [f"{k} [{fmt(lo)}, {fmt(hi)}]" for k, (lo, hi) in ci.items() if not nuisance(k)]
        if rows:
            diag.append(f"{prefix}95 % intervals: " + "; ".join(rows))
    diag += correlation_rows(diagnostics.get("correlation"), prefix)
    for k, v in nested:                 # a heading per block, its lines indented under it
        inner = diagnostic_rows(v, prefix + "  ", depth - 1)
        if inner:
            diag += [f"{prefix}{k}:"] + inner
    return diag


def packed(items: list[str], prefix: str = "", width: int = 96) -> list[str]:
    """Short ``key = value`` items joined into lines of at most ``width`` characters."""
    lines, cur = [], ""
    for it in items:
        if cur and len(prefix) + len(cur) + 2 + len(it) > width:
            lines.append(prefix + cur)
            cur = ""
        cur = f"{cur}, {it}" if cur else it
    return lines + ([prefix + cur] if cur else [])


def correlation_rows(corr, prefix: str = "") -> list[str]:
    """Correlations between physical parameters, and the strongest one of a physical
    parameter with a nuisance (an initial state), on one line."""
    if not isinstance(corr, dict) or len(corr.get("names", [])) < 2:
        return []
    names, R = corr["names"], corr["matrix"]
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))]
    phys = [(i, j) for i, j in pairs if not nuisance(names[i]) and not nuisance(names[j])]
    out = []
    shown = phys if len(phys) <= 10 else [(i, j) for i, j in phys if abs(R[i][j]) >= 0.5]
    if shown:
        out.append(f"{prefix}correlation: " + "; ".join(
            f"{names[i]}~{names[j]} {R[i][j]:+.3f}" for i, j in shown)
            + (f" (the other {len(phys) - len(shown)} pairs below 0.5)"
               if len(shown) < len(phys) else ""))
    elif phys:
        out.append(f"{prefix}correlation: all {len(phys)} pairs below 0.5 in magnitude")
    mixed = [(abs(R[i][j]), i, j) for i, j in pairs if nuisance(names[i]) != nuisance(names[j])]
    if mixed:
        _, i, j = max(mixed)
        out.append(f"{prefix}strongest correlation with an initial state: {names[i]}~{names[j]} "
                   f"{R[i][j]:+.3f} (the {sum(map(nuisance, names))} initial states' own "
                   "correlations are in the parameter file)")
    return out


def input_rows(provenance: dict[str, Any]) -> list[str]:
    return [f"{i['path']}{':' + i['run'] if i.get('run') else ''}  sha256 {i['sha256']}"
            for i in provenance.get("inputs", [])]


def no_parameters_text(r) -> str:
    """Why a report's parameter table is empty."""
    if r.matrices:
        return (f"none: {r.experiment} gives matrices ({', '.join(r.matrices)}), in the "
                "parameter file (-o) and the JSON output, not scalar parameters")
    return (f"none: {r.experiment} identifies no parameters from this data; its findings are "
            "the diagnostics, tables and figures below")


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
    """The report of one experiment run (:class:`heli_id.workflows.runner.Outcome`)."""
    r = outcome.result
    files = [os.path.basename(i["path"]) for i in outcome.provenance.get("inputs", [])]
    rig = outcome.params.rig_id or ", ".join(files[:2]) + (" …" if len(files) > 2 else "") \
        or "rig not named"                 # a log of no named rig: say which log
    up = [f"{k} = {value_text(p)}" for k, p in r.upstream_used.items()]
    opts = [", ".join(f"{k} = {v}" for k, v in r.options.items())] if r.options else []
    cmd = [outcome.provenance["command"]] if outcome.provenance.get("command") else []
    sections = [("Parameters", parameter_rows(r.parameters) or [no_parameters_text(r)]),
                ("Upstream parameters used", up),
                ("Diagnostics", diagnostic_rows(r.diagnostics)), ("Warnings", list(r.warnings)),
                ("Notes", list(r.notes)), ("Options", opts),
                ("Inputs", input_rows(outcome.provenance)), ("Reproduce with", cmd)]
    figs = figures() if figures is not None else r.all_figures()
    return Document(title or f"heli-id {r.experiment} — {rig}", sections, figs, list(r.tables))
