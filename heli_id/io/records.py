"""Logged records, and CSV loading as fixed by ``interface.md`` (HDF5: :mod:`heli_id.io.hdf5`).

A :class:`Record` is one run: equal-length numeric signals in canonical units, optional
text columns an experiment declared categorical, metadata, and where it came from (path,
SHA-256, run name) for provenance. Every refusal is an :class:`InputError` whose one line
names the file, the column or line, and what is wrong.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import re
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.units import factor, implausible, split_name_unit

_DELIMITERS = (",", ";", "\t")
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


@dataclass(frozen=True)
class Record:
    """One run of logged data.

    ``columns`` hold float arrays in canonical units (time in s, angles in rad, ...);
    ``text`` holds categorical columns (such as ``axis``) as lists of strings;
    ``lines`` gives the source line (CSV) or index (HDF5) of every row, for messages.
    """

    path: str
    columns: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    text: dict[str, list[str]] = field(default_factory=dict)
    sha256: str = ""
    run: str | None = None
    lines: np.ndarray | None = None
    # metadata keys an experiment looked at (shared by the windows of one record): a --set
    # key that nothing reads is refused rather than ignored
    reads: set[str] = field(default_factory=set, compare=False, repr=False)
    # columns whose unit the file states ([unit] or a unit attribute), and that unit
    stated: tuple[tuple[str, str], ...] = ()

    @property
    def labelled(self) -> frozenset[str]:
        return frozenset(n for n, _ in self.stated)

    def unit(self, name: str) -> str:
        """The canonical unit of a signal (its values are in it): from its name when the
        interface knows it, else from the unit its file states; '1' when neither says."""
        from heli_id.io.units import canonical_unit

        return canonical_unit(name, dict(self.stated).get(name))

    # ----------------------------------------------------------------- access
    @property
    def label(self) -> str:
        """File name, with the HDF5 run when there is one."""
        return f"{self.path}:{self.run}" if self.run else self.path

    @property
    def n(self) -> int:
        for v in self.columns.values():
            return len(v)
        for v in self.text.values():
            return len(v)
        return 0

    def has(self, name: str) -> bool:
        return name in self.columns or name in self.text

    def line_of(self, index: int) -> str:
        if self.lines is not None:
            return f"line {int(self.lines[index])}"
        return f"row {index}"

    def signal(self, name: str) -> np.ndarray:
        """A used numeric signal: present and finite everywhere, or refused."""
        if name in self.text:
            raise InputError(f"{self.label}: column '{name}' is not numeric")
        if name not in self.columns:
            raise self.missing([name])
        x = self.columns[name]
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{self.label}: column '{name}', {self.line_of(i)}: "
                             f"{'NaN or empty' if np.isnan(x[i]) else 'Inf'} in a used signal")
        return x

    def missing(self, names: Sequence[str], hint: str = "") -> InputError:
        """The refusal of a record that lacks every one of ``names`` (alternatives), with what
        a user most likely meant: another case, a unit in parentheses, a near name."""
        have = list(self.columns) + list(self.text)
        want = " or ".join(f"'{n}'" for n in names)
        return InputError(f"{self.label}: missing column {want} (columns: "
                          f"{', '.join(have) or 'none'}){hint or column_hint(names, have)}"
                          + ("; name the columns of this MATLAB log with --columns"
                             if self.meta.get("mat_columns_named_by") == "default" else ""))

    def categorical(self, name: str) -> list[str]:
        if name not in self.text:
            if name in self.columns:
                raise InputError(f"{self.label}: column '{name}' must hold text labels")
            raise self.missing([name])
        return self.text[name]

    def has_meta(self, key: str) -> bool:
        self.reads.add(key)
        return key in self.meta

    def meta_value(self, key: str, default: Any = None) -> Any:
        self.reads.add(key)
        return self.meta.get(key, default)

    def meta_float(self, key: str, default: float | None = None, *, hint: str = "") -> float:
        """A numeric metadata value; missing without default is an error naming --set."""
        self.reads.add(key)
        if key in self.meta:
            v = self.meta[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(f"{self.label}: metadata '{key}' = {v!r} is not a number")
            if not math.isfinite(v):
                raise InputError(f"{self.label}: metadata '{key}' is not finite")
            return float(v)
        if default is not None:
            return float(default)
        extra = f" ({hint})" if hint else ""
        raise InputError(f"{self.label}: needs metadata '{key}'{extra}; supply it in the file "
                         f"header ('# {key}: VALUE') or with --set {key}=VALUE")

    def value_per_row(self, key: str, default: float | None = None, *, hint: str = "") -> np.ndarray:
        """``key`` as a column if there is one, else the metadata value repeated."""
        if key in self.columns:
            return self.signal(key)
        return np.full(self.n, self.meta_float(key, default, hint=hint))

    def require_samples(self, minimum: int, what: str) -> None:
        if self.n < minimum:
            raise InputError(f"{self.label}: {self.n} rows, too few for {what} (needs {minimum})")

    def uniform_time(self, minimum: int = 50, what: str = "a dynamic fit",
                     any_rate: bool = False) -> np.ndarray:
        """The time column of a uniformly sampled record with at least ``minimum`` samples
        (dynamic fits integrate at the sample time). A sample time no rig has (beyond
        1e-5 … 1 s) is refused as a unit mistake only when the column states no unit and the
        caller knows a rig's physics (``any_rate`` False: the rigs' own experiments); the
        generic methods take any sample time (:meth:`time_hint` says the guess)."""
        t = self.signal("t")
        self.require_samples(minimum, what)
        d = np.diff(t)
        dt = float(np.median(d))
        if not any_rate and "t" not in self.labelled and (dt > 1.0 or dt < 1e-5):
            guess = "milliseconds? name the column 't [ms]'" if dt > 1.0 else \
                "microseconds read as seconds? check the unit of 't'"
            raise InputError(f"{self.label}: column 't': a sample time of {dt:g} s is not "
                             f"a rig's ({what} needs 1e-5 … 1 s): {guess}")
        if np.max(np.abs(d - d.mean())) > 1e-3 * d.mean():
            i = int(np.argmax(np.abs(d - d.mean()))) + 1
            raise InputError(f"{self.label}: column 't', {self.line_of(i)}: the record is not "
                             f"uniformly sampled (dynamic fits integrate at the sample time)")
        return t

    def time_hint(self) -> str | None:
        """A warning when a time column without a unit samples beyond 1e-5 … 1 s (a unit
        mistake, or a slow process: a generic method believes it and says so)."""
        if "t" in self.labelled or "t" not in self.columns or self.n < 2:
            return None
        dt = float(np.median(np.diff(self.columns["t"])))
        if 1e-5 <= dt <= 1.0:
            return None
        return (f"{self.label}: column 't' states no unit and samples every {dt:g} s: taken as "
                f"seconds (if it is not, name the column 't [ms]' or 't [s]')")

    def signal_or_level(self, name: str, default: float | None = None) -> np.ndarray:
        """A command as a column, or a constant level from the metadata (``--set u1=…``)."""
        if self.has(name):
            return self.signal(name)
        if self.has_meta(name) or default is not None:
            return np.full(self.n, self.meta_float(name, default))
        raise InputError(f"{self.label}: needs the command '{name}' as a column or as metadata "
                         f"(--set {name}=VALUE)")

    # ------------------------------------------------------------ transforms
    def select(self, mask: np.ndarray) -> "Record":
        mask = np.asarray(mask)
        cols = {k: v[mask] for k, v in self.columns.items()}
        idx = np.flatnonzero(mask) if mask.dtype == bool else mask
        text = {k: [v[i] for i in idx] for k, v in self.text.items()}
        lines = self.lines[mask] if self.lines is not None else None
        return replace(self, columns=cols, text=text, lines=lines)

    def window(self, t_start: float | None = None, t_end: float | None = None) -> "Record":
        """Only the part with t_start <= t <= t_end (``--t-start``, ``--t-end``)."""
        if t_start is None and t_end is None:
            return self
        t = self.signal("t")
        mask = np.ones(t.size, bool)
        if t_start is not None:
            mask &= t >= t_start
        if t_end is not None:
            mask &= t <= t_end
        if t_start is not None and t_end is not None and t_start >= t_end:
            raise InputError(f"--t-start {t_start:g} s is not before --t-end {t_end:g} s")
        if mask.sum() < 2:
            window = " and ".join(w for w in (
                f"--t-start {t_start:g} s" if t_start is not None else "",
                f"--t-end {t_end:g} s" if t_end is not None else "") if w)
            span = (f"the record spans {t[0]:g} to {t[-1]:g} s" if t.size else
                    "the record has no rows")
            raise InputError(f"{self.label}: no samples {'between' if ' and ' in window else 'with'} "
                             f"{window} ({span})")
        return self.select(mask)

    def with_meta(self, overrides: Mapping[str, Any]) -> "Record":
        if not overrides:
            return self
        return replace(self, meta={**self.meta, **overrides})


def column_hint(names: Sequence[str], have: Sequence[str]) -> str:
    """"; names are case-sensitive: …", "; units go in square brackets: …" or "; did you
    mean …" for columns ``names`` that ``have`` lacks, or ""."""
    from heli_id.errors import close_matches

    lower = {h.lower(): h for h in have}
    for n in names:
        if n.lower() in lower:
            return (f"; names are case-sensitive: rename '{lower[n.lower()]}' to '{n}'")
    for h in have:
        m = re.fullmatch(r"\s*([^()\[\]]+?)\s*\(([^()]+)\)\s*", h)
        if m and m.group(1) in names:
            return f"; units go in square brackets: write '{m.group(1)} [{m.group(2)}]'"
    close = [c for n in names for c in close_matches(n, have, cutoff=0.75, n=1)]
    return f"; did you mean '{close[0]}'?" if close else ""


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
def parse_value(text: str) -> Any:
    """Metadata value: numbers as numbers, true/false as booleans, else the text."""
    s = text.strip()
    low = s.lower()
    if low == "true":
        return True
    if low == "false":
        return False
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def metadata_entry(where: str, key_text: str, value_text: str) -> tuple[str, Any]:
    try:
        key, unit = split_name_unit(key_text)
    except ValueError as e:
        raise InputError(f"{where}: {e}") from None
    value = parse_value(value_text)
    if unit is not None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}: '{key_text}' has a unit but {value_text.strip()!r} "
                             "is not a number")
        try:
            value = float(value) * factor(key, unit)
        except ValueError as e:
            raise InputError(f"{where}: '{key_text}': {e}") from None
    return key, value


def parse_assignment(text: str, option: str = "--set") -> tuple[str, Any]:
    """``KEY=VALUE`` (``--set``, ``--init``); ``KEY [unit]=VALUE`` converts the value."""
    if "=" not in text:
        raise InputError(f"{option} {text!r}: expected KEY=VALUE")
    k, v = text.split("=", 1)
    if not k.strip():
        raise InputError(f"{option} {text!r}: empty key")
    return metadata_entry(f"{option} {text!r}", k, v)


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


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
        data = _read_bytes(path)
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


def check_time(rec: Record) -> None:
    if "t" not in rec.columns:
        return
    t = rec.columns["t"]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"{rec.label}: column 't', {rec.line_of(int(bad[0]))}: time is not finite")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        j = int(bad[0]) + 1
        raise InputError(f"{rec.label}: column 't', {rec.line_of(j)}: time is not strictly "
                         f"increasing ({t[j - 1]:g} then {t[j]:g} s)")


def _read_bytes(path: str) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a data file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None


def load_records(path: str | os.PathLike, *, run: str | Iterable[str] | None = None,
                 overrides: Mapping[str, Any] | None = None, categorical: Iterable[str] = (),
                 table_columns: Iterable[str] = (), columns=None,
                 var: str | None = None) -> list[Record]:
    """Every run in ``path`` (CSV: one; HDF5: see :func:`load_hdf5`), with ``--set``
    overrides applied to the metadata."""
    path = os.fspath(path)
    data = _read_bytes(path)
    from heli_id.io.matlab import is_mat

    if is_mat(data[:520]):
        from heli_id.io.matlab import load_mat

        if run:
            raise InputError(f"{path}: --run names HDF5 runs; a .mat file holds variables: "
                             "pick one with --var NAME")
        recs = [load_mat(path, data, columns, var)]
    elif columns is not None or var is not None:
        raise InputError(f"{path}: --columns and --var are for MATLAB .mat files; this is "
                         f"{'an HDF5' if data[:8] == HDF5_SIGNATURE else 'a CSV'} file")
    elif data[:8] == HDF5_SIGNATURE:
        from heli_id.io.hdf5 import load_hdf5

        recs = load_hdf5(path, data, run=run, table_columns=table_columns,
                         categorical=categorical)
    else:
        if run:
            name = run if isinstance(run, str) else list(run)[0]
            raise InputError(f"{path}: --run {name}: only HDF5 files hold named runs")
        recs = [load_csv(path, data, categorical=categorical, known=table_columns)]
    recs = [r.with_meta(overrides or {}) for r in recs]
    for r in recs:
        check_magnitude(r)
        check_plausible(r, set(overrides or {}))
    return recs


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


def check_plausible(rec: Record, overridden: set[str] = frozenset()) -> None:
    """Refuse columns and metadata whose values no rig can show (a unit mistake)."""
    for name, values in rec.columns.items():
        if name in rec.labelled:        # the file states the unit: not a unit mistake
            continue
        why = implausible(name, values)
        if why:
            raise InputError(f"{rec.label}: column '{name}' {why}")
    for key, value in rec.meta.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        why = implausible(key, [value])
        if why:
            where = f"--set {key}" if key in overridden else f"metadata '{key}'"
            raise InputError(f"{rec.label}: {where} = {value:g} {why}")


def csv_text(columns: Mapping[str, Any], meta: Mapping[str, Any] | None = None,
             precision: int = 9) -> str:
    """A CSV document in the interface's convention: ``# key: value`` metadata, a header
    (names may carry ``[unit]``), numeric or text rows."""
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
        return f"{float(v):.{precision}g}"
    for i in range(n):
        out.write(",".join(cell(c[i]) for c in cols) + "\n")
    return out.getvalue()


def write_csv(path: str | os.PathLike, columns: Mapping[str, Any],
              meta: Mapping[str, Any] | None = None, precision: int = 9) -> None:
    from heli_id.io.atomic import write_text

    write_text(path, csv_text(columns, meta, precision))
