"""CSV loading as fixed by ``interface.md`` and the loader dispatch :func:`load_records`
(HDF5: :mod:`heli_id.io.hdf5`, MATLAB: :mod:`heli_id.io.matlab`; the :class:`Record` type
itself: :mod:`heli_id.io.record`, re-exported here).

A :class:`Record` is one run: equal-length numeric signals in canonical units, optional
text columns an experiment declared categorical, metadata, and where it came from (path,
SHA-256, run name) for provenance. Every refusal is an :class:`InputError` whose one line
names the file, the column or line, and what is wrong.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.record import (HDF5_SIGNATURE, Record, check_time, column_hint,  # noqa: F401
                               metadata_entry, parse_value, read_bytes, sha256_hex)
from heli_id.io.units import factor, split_name_unit

_DELIMITERS = (",", ";", "\t")


def looks_like_toml(lines: Sequence[str]) -> str | None:
    """What a TOML file given as data is ("a parameter file", "a batch manifest", …)."""
    first = next((ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")),
                 "")
    if not re.fullmatch(r"\[\[?[A-Za-z_][\w.\-]*\]\]?", first):
        return None
    body = "\n".join(lines)
    if "[heli_id]" in body or "[parameters." in body:
        return "a heli-id parameter file: give it with --params"
    if "[[run]]" in body:
        return "a batch manifest: run it with heli-id batch"
    if "[[loop]]" in body:
        return "a controller file: give it to validate or simulate with --controller"
    return "a TOML file, not a data log (parameter files go with --params)"


# ---------------------------------------------------------------- parsing
def parse_assignment(text: str, option: str = "--set") -> tuple[str, Any]:
    """``KEY=VALUE`` (``--set``, ``--init``); ``KEY [unit]=VALUE`` converts the value."""
    if "=" not in text:
        raise InputError(f"{option} {text!r}: expected KEY=VALUE")
    k, v = text.split("=", 1)
    if not k.strip():
        raise InputError(f"{option} {text!r}: empty key")
    return metadata_entry(f"{option} {text!r}", k, v)


def _columns_from_header(path: str, cells: list[str],
                         lineno: int) -> list[tuple[str, float, str]]:
    """(name, factor to canonical units, the unit stated or "") of every header cell."""
    out, seen = [], set()
    for cell in cells:
        try:
            name, unit = split_name_unit(cell)
        except ValueError:
            raise InputError(f"{path}: line {lineno}: empty or unreadable column name "
                             f"{cell!r}") from None
        if name in seen:
            raise InputError(f"{path}: duplicate column '{name}' (line {lineno})")
        seen.add(name)
        try:
            f = factor(name, unit)
        except ValueError as e:
            raise InputError(f"{path}: column '{cell.strip()}': {e}") from None
        out.append((name, f, unit or ""))
    return out


def _parse_float(cell: str) -> float | None:
    s = cell.strip()
    if s == "":
        return math.nan
    try:
        return float(s)
    except ValueError:
        return None


def _decode(path: str, data: bytes) -> list[str]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")          # decodes anything
    if "\x00" in text:
        raise InputError(f"{path}: not a text file (NUL bytes)")
    return text.splitlines()


def _leading_metadata(path: str, lines: list[str]) -> tuple[dict[str, Any], int]:
    """Metadata of the leading comment lines ``# key: value`` (other comments skipped), and
    the index of the header row."""
    meta: dict[str, Any] = {}
    i = 0
    while i < len(lines) and (lines[i].lstrip().startswith("#") or not lines[i].strip()):
        body = lines[i].lstrip()[1:].strip() if lines[i].strip() else ""
        if ":" in body:
            k, v = body.split(":", 1)
            if k.strip() and " " not in k.strip().split("[")[0].strip():
                key, value = metadata_entry(f"{path}: line {i + 1}", k, v)
                meta[key] = value
        i += 1
    if i >= len(lines):
        raise InputError(f"{path}: no header row (the file is empty or only comments)")
    return meta, i


def _table(path: str, reader, names: list[str], first_line: int, text_cols: set[int],
           known: Sequence[str] = ()):
    """The numeric values (column-wise), text cells and source line of every data row;
    ``known``: the column names the reader expects (for the hint of a refusal)."""
    ncol = len(names)
    values: list[list[float]] = [[] for _ in range(ncol)]
    texts: dict[int, list[str]] = {j: [] for j in text_cols}
    rowlines: list[int] = []
    for k, row in enumerate(reader):
        lineno = first_line + k
        if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        if len(row) != ncol:
            raise InputError(f"{path}: line {lineno}: {len(row)} cells, but the header has "
                             f"{ncol} columns")
        for j, cell in enumerate(row):
            if j in texts:
                texts[j].append(cell.strip())
                values[j].append(math.nan)
                continue
            v = _parse_float(cell)
            if v is None:
                case = [k for k in known if k.lower() == names[j].lower() and k != names[j]]
                raise InputError(f"{path}: column '{names[j]}', line {lineno}: "
                                 f"{cell.strip()!r} is not a number" + (
                                     f"; names are case-sensitive: rename '{names[j]}' to "
                                     f"'{case[0]}'" if case else ""))
            values[j].append(v)
        rowlines.append(lineno)
    return values, texts, rowlines


def _fast_table(lines: list[str], start: int, delim: str, ncol: int) -> np.ndarray | None:
    """Every data row at once by numpy's C reader (no Python per row: a million rows in well
    under a second), or None when the table needs the row-by-row reader, which then says what
    is wrong or reads what this one does not: a comment or blank line, a quote, an empty or
    unreadable cell, a row of another width."""
    import warnings

    body = lines[start:]
    if not body:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            arr = np.loadtxt(body, delimiter=delim, comments=None, ndmin=2, dtype=float)
    except (ValueError, TypeError, Warning):
        return None
    return arr if arr.shape == (len(body), ncol) else None


def load_csv(path: str, data: bytes | None = None, categorical: Iterable[str] = (),
             known: Iterable[str] = ()) -> Record:
    """Read one CSV record (see the module docstring and ``interface.md``); ``known``: other
    column names the reader expects (for the hints of refusals)."""
    if data is None:
        data = read_bytes(path)
    lines = _decode(path, data)
    what = looks_like_toml(lines)
    if what:
        raise InputError(f"{path}: this is {what}")
    meta, i = _leading_metadata(path, lines)
    header_line = lines[i]
    delim = max(_DELIMITERS, key=header_line.count)
    if header_line.count(delim) == 0:
        delim = ","
    cols = _columns_from_header(path, next(csv.reader([header_line], delimiter=delim)), i + 1)
    names = [c[0] for c in cols]
    cat = set(categorical)
    fast = None if cat & set(names) else _fast_table(lines, i + 1, delim, len(names))
    if fast is not None:
        values, texts, rowlines = list(fast.T), {}, range(i + 2, i + 2 + fast.shape[0])
    else:
        reader = csv.reader(io.StringIO("\n".join(lines[i + 1:])), delimiter=delim)
        values, texts, rowlines = _table(path, reader, names, i + 2,
                                         {j for j, n in enumerate(names) if n in cat},
                                         sorted(cat | set(known)))
    columns = {name: np.asarray(values[j], float) * f for j, (name, f, _) in enumerate(cols)
               if j not in texts}
    rec = Record(path=path, columns=columns, meta=meta,
                 text={names[j]: v for j, v in texts.items()}, sha256=sha256_hex(data),
                 lines=np.asarray(rowlines, int),
                 stated=tuple((n, u) for n, _, u in cols if u))
    check_time(rec)
    return rec


HUGE = 1e150          # beyond it x² > 1e300: a sum of squares of a record overflows a double


def check_magnitude(rec: Record) -> None:
    """Refuse values beyond ±1e150 (their squares overflow the sums every fit forms), in one
    line naming the column and the line; nothing else is assumed about magnitudes."""
    with np.errstate(invalid="ignore"):
        for name, values in rec.columns.items():
            v = np.asarray(values).ravel()
            if v.dtype.kind != "f":
                continue
            bad = np.flatnonzero(np.isfinite(v) & (np.abs(v) > HUGE))   # nan, inf: where used
            if bad.size:
                raise InputError(f"{rec.label}: column '{name}', {rec.line_of(int(bad[0]))}: "
                                 f"{v[bad[0]]:g} is too large to fit (|x| > {HUGE:g})")


def csv_text(columns: Mapping[str, Any], meta: Mapping[str, Any] | None = None,
             precision: int | None = 9) -> str:
    """A CSV document in the interface's convention: ``# key: value`` metadata, a header
    (names may carry ``[unit]``), numeric or text rows; numbers to ``precision`` significant
    digits, or (None) in the shortest form that reads back exactly (``repr`` of the double)."""
    out = io.StringIO()
    for k, v in (meta or {}).items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        out.write(f"# {k}: {v}\n")
    names = list(columns)
    out.write(",".join(names) + "\n")
    cols = [columns[n] for n in names]
    n = len(cols[0]) if cols else 0

    def cell(v):
        if isinstance(v, str):
            return v
        return repr(float(v)) if precision is None else f"{float(v):.{precision}g}"
    for i in range(n):
        out.write(",".join(cell(c[i]) for c in cols) + "\n")
    return out.getvalue()


def write_csv(path: str | os.PathLike, columns: Mapping[str, Any],
              meta: Mapping[str, Any] | None = None, precision: int | None = 9) -> None:
    from heli_id.io.atomic import write_text

    write_text(path, csv_text(columns, meta, precision))
