"""The appendix of a report: everything in the diagnostics that page 1 does not show, as
tables (a name and its value; lists of records and matrices as tables of their own), never as
a Python list or dict."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from heli_id.report.figures import Table
from heli_id.report.text import fmt, plain, table_lines

Section = tuple[str, list[str]]
ON_PAGE_ONE = ("validation", "validation_fit_percent", "poles_continuous", "zeros_continuous")
NAME_WIDTH = 34


def _scalarish(v: Any) -> bool:
    """A value one table row holds: a scalar, a list of scalars (or [re, im] pairs), an
    object of scalars."""
    if isinstance(v, (int, float, str, bool)) or v is None:
        return True
    if isinstance(v, (list, tuple)):
        return all(isinstance(x, (int, float, str, bool)) or (
            isinstance(x, (list, tuple)) and all(isinstance(y, (int, float)) for y in x))
            for x in v)
    if isinstance(v, Mapping):
        return all(isinstance(x, (int, float, str, bool)) or x is None for x in v.values())
    return False


def _records(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def record_table(title: str, rows: Sequence[Mapping[str, Any]]) -> Table:
    """A list of objects as a table, one column per key (in order of appearance)."""
    cols: list[str] = []
    for r in rows:
        cols += [str(k) for k in r if str(k) not in cols]
    return Table(title, ["#"] + cols, [[str(i + 1)] + [plain(r.get(c, "")) for c in cols]
                                       for i, r in enumerate(rows)])


def correlation_table(corr: Mapping[str, Any], title: str = "correlation") -> Table | None:
    names, R = list(corr.get("names") or []), corr.get("matrix") or []
    if len(names) < 2:
        return None
    return Table(title, [""] + names, [[n] + [f"{x:+.3f}" for x in row]
                                       for n, row in zip(names, R)])


def interval_table(ci: Mapping[str, Any]) -> Table:
    return Table("95 % intervals", ["parameter", "lower", "upper"],
                 [[k, fmt(float(lo)), fmt(float(hi))] for k, (lo, hi) in ci.items()])


def matrix_table(name: str, value, unit: str = "") -> Table:
    rows = value if value and isinstance(value[0], (list, tuple)) else [value]
    title = f"{name}" + (f" [{unit}]" if unit and unit != "1" else "")
    return Table(title, ["row"] + [str(j + 1) for j in range(len(rows[0]) if rows else 0)],
                 [[str(i + 1)] + [fmt(float(x)) for x in r] for i, r in enumerate(rows)])


def key_values(pairs: Sequence[tuple[str, Any]]) -> list[str]:
    """Name/value rows of a two-column table (the value wrapped, not cut)."""
    w = min(NAME_WIDTH, max([4] + [len(k) for k, _ in pairs]))
    return [f"{k:<{w}}  {plain(v)}" for k, v in pairs]


def diagnostics_sections(d: Mapping[str, Any], head: str = "Diagnostics") -> list[Section]:
    """The diagnostics as sections of tables: the scalars of each block as name/value rows,
    records, intervals and correlations as tables, each nested block under its own heading."""
    if head != "Diagnostics" and d and all(isinstance(v, Mapping) for v in d.values()):
        return [s for k, v in d.items() for s in diagnostics_sections(v, f"{head} — {k}")]
    pairs, tables, nested = [], [], []
    for k, v in d.items():
        if k in ON_PAGE_ONE:
            continue
        if k == "correlation" and isinstance(v, Mapping):
            t = correlation_table(v)
            tables += [t] if t else []
        elif k == "ci95" and isinstance(v, Mapping):
            tables.append(interval_table(v))
        elif _records(v):
            tables.append(record_table(k, v))
        elif _scalarish(v):
            pairs.append((k, v))
        elif isinstance(v, Mapping):
            nested.append((k, v))
        else:
            pairs.append((k, v))
    out: list[Section] = [(head, key_values(pairs))] if pairs else []
    out += [(f"{head}: {t.title}", table_lines(t)) for t in tables]
    for k, v in nested:
        out += diagnostics_sections(v, f"{head} — {k}")
    return out


def appendix_sections(diagnostics: Mapping[str, Any], *, options: Mapping[str, Any] = {},
                      upstream: Sequence[str] = (), matrices: Mapping[str, Any] = {},
                      inputs: Sequence[str] = (), command: str = "",
                      tables: Sequence[Table] = ()) -> list[Section]:
    """The appendix: options, upstream parameters, the experiment's tables, the matrices,
    every diagnostic, the inputs with their hashes and the command that reproduces it."""
    out: list[Section] = [("Appendix", ["what the fit computed beyond page 1; the parameter "
                                        "file and --json keep every digit"])]
    if options:
        out.append(("Options", key_values(list(options.items()))))
    if upstream:
        out.append(("Upstream parameters used", list(upstream)))
    out += [(t.title, table_lines(t)) for t in tables]
    for name, m in matrices.items():
        v = m.get("value") if isinstance(m, Mapping) else None
        if isinstance(v, list) and v and all(isinstance(x, (int, float)) or isinstance(x, list)
                                             for x in v):
            try:
                t = matrix_table(f"matrix {name}", v, str(m.get("unit", "")))
            except (TypeError, ValueError):
                continue
            out.append((t.title, table_lines(t)))
    out += diagnostics_sections(diagnostics)
    out += [("Inputs", list(inputs)), ("Reproduce with", [command] if command else [])]
    return [s for s in out if s[1]]
