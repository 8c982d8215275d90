"""Numbers and tables as text: values rounded to their standard errors, parameter tables,
plain tables in monospace columns, and any diagnostics value without a Python repr."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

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




def no_parameters_text(r) -> str:
    """Why a report's parameter table is empty."""
    if r.matrices:
        return (f"none: {r.experiment} gives matrices ({', '.join(r.matrices)}), in the "
                "parameter file (-o) and the JSON output, not scalar parameters")
    return (f"none: {r.experiment} identifies no parameters from this data; its findings are "
            "the diagnostics, tables and figures below")


CELL = 48             # characters of a table cell at most (a longer one is cut)


def table_groups(t, width: int = 100) -> list[list[str]]:
    """A table's lines (header first) per column group: a table wider than ``width``
    characters is split into groups, each repeating the first (name) column."""
    widths = [max(len(str(c)), *(len(fmt(r[i])) for r in t.rows)) if t.rows else len(str(c))
              for i, c in enumerate(t.columns)]
    widths = [min(w, CELL) for w in widths]

    def line(cells, cols):     # the first column (a name) left-aligned, numbers right
        return "  ".join(f"{cells[i][:CELL]:<{widths[i]}}" if i == 0 else
                         f"{cells[i][:CELL]:>{widths[i]}}" for i in cols).rstrip()
    return [[line([str(c) for c in t.columns], cols)]
            + [line([fmt(v) for v in row], cols) for row in t.rows]
            for cols in column_groups(widths, width)]


def table_lines(t, width: int = 100) -> list[str]:
    """A table's lines, its column groups one under the other."""
    out: list[str] = []
    for k, lines in enumerate(table_groups(t, width)):
        out += ([""] if k else []) + lines
    return out


def column_groups(widths: Sequence[int], width: int) -> list[list[int]]:
    """Column indices per group: the first column in every group, then as many of the others,
    in order, as fit in ``width`` characters (two spaces between columns)."""
    groups, cur = [], [0]
    used = widths[0] if widths else 0
    for i in range(1, len(widths)):
        if len(cur) > 1 and used + 2 + widths[i] > width:
            groups.append(cur)
            cur, used = [0], widths[0]
        cur.append(i)
        used += 2 + widths[i]
    return groups + [cur]


def plain(v: Any) -> str:
    """Any diagnostics value as text, without a Python repr: numbers to six digits, lists
    joined by commas ([re, im] pairs as complex numbers), objects as ``key = value`` pairs."""
    if isinstance(v, bool) or v is None:
        return {True: "yes", False: "no", None: "—"}[v]
    if isinstance(v, (int, float, str)):
        return fmt(v)
    if isinstance(v, Mapping):
        return "; ".join(f"{k} = {plain(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (list, tuple)) and len(x) == 2 and
                     all(isinstance(y, (int, float)) for y in x) for x in v):
            return ", ".join(complex_text(a, b) for a, b in v)
        return ", ".join(plain(x) for x in v)
    return fmt(v)


def complex_text(re: float, im: float, digits: int = 4) -> str:
    """``−0.335 ± 0.949j`` style: a complex number in a sentence (one of a pair)."""
    if im == 0:
        return f"{re:.{digits}g}".replace("-", "\u2212", 1)
    return (f"{re:.{digits}g}".replace("-", "\u2212", 1)
            + f" {'+' if im > 0 else chr(0x2212)} {abs(im):.{digits}g}j")
