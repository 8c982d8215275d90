"""The :class:`Record` type (one logged run) and the small helpers every loader shares.

Loaders (:mod:`heli_id.io.csv` for CSV and the dispatch, :mod:`heli_id.io.hdf5`,
:mod:`heli_id.io.matlab`) import this module; it imports none of them.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.units import factor, split_name_unit

#: the first eight bytes of an HDF5 file (and of a MATLAB v7.3 file's HDF5 part, at 512)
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

    def window(self, t_start: float | None = None, t_end: float | None = None,
               options: tuple[str, str] = ("--t-start", "--t-end")) -> "Record":
        """Only the part with t_start <= t <= t_end (``options``: the names a refusal gives
        them, ``--t-start``, ``--t-end`` unless a validation window's)."""
        if t_start is None and t_end is None:
            return self
        t = self.signal("t")
        mask = np.ones(t.size, bool)
        if t_start is not None:
            mask &= t >= t_start
        if t_end is not None:
            mask &= t <= t_end
        start, end = options
        if t_start is not None and t_end is not None and t_start >= t_end:
            raise InputError(f"{start} {t_start:g} s is not before {end} {t_end:g} s")
        if mask.sum() < 2:
            window = " and ".join(w for w in (
                f"{start} {t_start:g} s" if t_start is not None else "",
                f"{end} {t_end:g} s" if t_end is not None else "") if w)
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


def read_bytes(path: str, limit: int | None = None) -> bytes:
    """A data file's bytes (its first ``limit`` only, when given), or one line saying why
    they cannot be read."""
    try:
        with open(path, "rb") as fh:
            return fh.read() if limit is None else fh.read(limit)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a data file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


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
