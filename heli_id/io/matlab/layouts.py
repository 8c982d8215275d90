"""Which layout a .mat file's variables are (separate vectors, a Simulink structure with
time, a matrix with time in a row or column) and the columns taken from it
(see :mod:`heli_id.io.matlab`)."""

from __future__ import annotations

import re
from typing import Any, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.matlab.values import (SIGNAL_NAME, Cell, Char, Num, Struct, StructArray,
                                      describe, not_numbers, read_variables, shape_text)
from heli_id.io.units import split_name_unit


# --------------------------------------------------------------------------------------
# names, labels, checks

def _parse_columns(path: str, columns) -> list:
    """--columns -> list of (name, unit) or None for '-'."""
    items = columns.split(",") if isinstance(columns, str) else list(columns)
    out, seen = [], set()
    for i, item in enumerate(items, 1):
        s = str(item).strip()
        if s == "-":
            out.append(None)
            continue
        try:
            name, unit = split_name_unit(s)
        except ValueError:
            raise InputError(f"{path}: --columns: entry {i} {s!r} is not a name "
                              "(use NAME, 'NAME [unit]' or '-' to skip)") from None
        if not SIGNAL_NAME.match(name):
            raise InputError(f"{path}: --columns: entry {i} {name!r} is not a signal name")
        if name in seen:
            raise InputError(f"{path}: --columns: duplicate column '{name}'")
        seen.add(name)
        out.append((name, unit))
    return out


def _label_list(v) -> list | None:
    """Strings of a signals.label value (char rows, cell of char), None if not text."""
    if isinstance(v, Char):
        return [r.strip() for r in v.rows if r.strip()]
    if isinstance(v, Cell):
        out = []
        for it in v.items.ravel(order="F"):
            if not isinstance(it, Char):
                return None
            out.append(" ".join(r.strip() for r in it.rows).strip())
        return out
    return None


def _labels_for(label_value, k: int):
    """(list of (name, unit)) for k columns from one signals.label, or (None, reason)."""
    texts = _label_list(label_value)
    if texts is None:
        return None, f"label is {describe(label_value)}"
    if not texts:
        return None, "label is empty"
    if len(texts) == 1 and k > 1:
        texts = [s for s in re.split(r"\s*[,;]\s*", texts[0]) if s]
    if len(texts) != k:
        return None, f"{len(texts)} label(s) for {k} column(s)"
    out = []
    for s in texts:
        s = s.strip()
        if s.startswith("<") and s.endswith(">"):          # Simulink bus/propagated names
            s = s[1:-1].strip()
        try:
            name, unit = split_name_unit(s)
        except ValueError:
            return None, f"label {s!r} is not a signal name"
        if not SIGNAL_NAME.match(name):
            return None, f"label {s!r} is not a signal name"
        out.append((name, unit))
    return out, None


def _numeric(path, where, v) -> np.ndarray:
    if not isinstance(v, Num):
        raise InputError(f"{path}: {where} is {not_numbers(v)}")
    return v.data


def _time_vector(path, where, v) -> np.ndarray:
    a = _numeric(path, where, v)
    if a.size == 0:
        raise InputError(f"{path}: {where} is empty")
    if a.ndim != 2 or min(a.shape) != 1:
        raise InputError(f"{path}: {where} ({describe(v)}) is not a vector")
    return a.ravel()


def _check_time(path: str, where: str, t: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"{path}: {where}: time is not finite at sample {int(bad[0])}")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        j = int(bad[0]) + 1
        raise InputError(f"{path}: {where}: time is not strictly increasing at sample {j} "
                          f"({t[j - 1]:g} then {t[j]:g} s)")


def _finish(path, named, t, cols, t_unit=None):
    """named: list of (name, unit) or None (skip) for the columns ``cols`` (n x k)."""
    names, units, keep = ["t"], [t_unit], []
    for j, nu in enumerate(named):
        if nu is None:
            continue
        if nu[0] in names:
            raise InputError(f"{path}: duplicate column '{nu[0]}'")
        names.append(nu[0])
        units.append(nu[1])
        keep.append(j)
    data = np.column_stack([t] + [cols[:, j] for j in keep]).astype(np.float64)
    return names, units, data


# --------------------------------------------------------------------------------------
# layouts

def _is_vector(v) -> bool:
    return isinstance(v, Num) and v.data.ndim == 2 and min(v.data.shape) == 1 and v.data.size > 1


def _is_matrix(v) -> bool:
    return isinstance(v, Num) and v.data.ndim == 2 and min(v.data.shape) >= 2


def _is_log_struct(v) -> bool:
    return isinstance(v, Struct) and ("time" in v.fields or "signals" in v.fields)


def _layout_vectors(path, variables, columns, meta):
    if columns is not None:
        vec = ", ".join(k for k, v in variables.items() if _is_vector(v))
        raise InputError(f"{path}: --columns names the rows or columns of a matrix or "
                          f"structure, but the file holds separate vectors ({vec}), named "
                          "by their variable names")
    t = _time_vector(path, "variable 't'", variables["t"])
    _check_time(path, "variable 't'", t)
    named, cols, skipped, values, text = [], [], {}, {}, {}
    for k, v in variables.items():
        if k == "t":
            continue
        if _is_vector(v) and v.data.size == t.size:
            named.append((k, None))
            cols.append(v.data.ravel())
        elif _is_vector(v):
            skipped[k] = f"{v.data.size} samples, t has {t.size}"
        elif isinstance(v, Num) and v.data.size == 1:
            values[k] = float(v.data.ravel()[0])
        elif isinstance(v, Char) and len(v.rows) == 1:
            text[k] = v.rows[0]
        else:
            skipped[k] = describe(v)
    cols_arr = np.column_stack(cols) if cols else np.empty((t.size, 0))
    names, units, data = _finish(path, named, t, cols_arr)
    meta.update(layout="vectors", variable=None, named_by="variables",
                values=values, text=text, skipped=skipped)
    return names, units, data


def _layout_struct(path, name, s: Struct, columns, meta):
    where = f"struct '{name}'"
    if "time" not in s.fields:
        raise InputError(f"{path}: {where} has no field 'time' (fields: "
                          f"{', '.join(s.fields)}); log a Simulink 'Structure with time'")
    tv = s.fields["time"]
    if isinstance(tv, Num) and tv.data.size == 0:
        raise InputError(f"{path}: {where} has an empty 'time' (Simulink 'Structure' "
                          "format); log a 'Structure with time'")
    t = _time_vector(path, f"{where} field 'time'", tv)
    if "signals" not in s.fields:
        raise InputError(f"{path}: {where} has no field 'signals' (fields: "
                          f"{', '.join(s.fields)})")
    sig = s.fields["signals"]
    if isinstance(sig, Struct):
        sigs = [sig.fields]
    elif isinstance(sig, StructArray) and sig.elements:
        sigs = sig.elements
    else:
        raise InputError(f"{path}: {where} field 'signals' is {not_numbers(sig)}"
                          if not isinstance(sig, Num) else
                          f"{path}: {where} field 'signals' is {describe(sig)}, not a struct "
                          "with 'values'")
    blocks, labels, reasons = [], [], []
    for i, el in enumerate(sigs):
        sname = "signals" if len(sigs) == 1 else f"signals({i + 1})"
        w = f"{where} field '{sname}.values'"
        if "values" not in el:
            raise InputError(f"{path}: {where} field '{sname}' has no field 'values'")
        a = _numeric(path, w, el["values"])
        if a.ndim != 2:
            raise InputError(f"{path}: {w} is {shape_text(a.shape)} (a matrix-valued "
                              "signal); log 1-D signals")
        transposed = False
        if a.shape[0] != t.size:
            if a.shape[1] == t.size:
                a, transposed = a.T, True
            else:
                raise InputError(f"{path}: {w} has {a.shape[0]} rows but 'time' has "
                                  f"{t.size} samples")
        meta.setdefault("transposed_values", []).append(transposed)
        blocks.append(a)
        if "label" in el:
            lab, why = _labels_for(el["label"], a.shape[1])
        else:
            lab, why = None, "no field 'label'"
        labels.append(lab)
        reasons.append(why)
    _check_time(path, f"{where} field 'time'", t)
    values = np.column_stack(blocks)
    k = values.shape[1]
    if columns is not None:
        named = _parse_columns(path, columns)
        if len(named) != k:
            raise InputError(f"{path}: --columns names {len(named)} column(s), but {where} "
                              f"has {k} signal column(s) in signals.values "
                              f"({shape_text(values.shape)}; time comes from 'time')")
        named_by = "columns"
    elif all(lab is not None for lab in labels) and \
            len({n for lab in labels for n, _ in lab} | {"t"}) == k + 1:
        named = [nu for lab in labels for nu in lab]
        named_by = "labels"
    else:
        named = [(f"{name}_{j}", None) for j in range(1, k + 1)]
        named_by = "default"
        meta["labels_ignored"] = "; ".join(r for r in reasons if r)
    names, units, data = _finish(path, named, t, values)
    block = s.fields.get("blockName")
    meta.update(layout="struct", variable=name, named_by=named_by,
                signals=len(sigs),
                block=block.rows[0] if isinstance(block, Char) and block.rows else None)
    return names, units, data


def _increasing(a: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(a)) and np.all(np.diff(a) > 0))


def _layout_matrix(path, name, v: Num, columns, meta):
    a = v.data
    r, c = a.shape
    named = _parse_columns(path, columns) if columns is not None else None
    by_shape = "rows" if c > r else "columns" if r > c else None
    if by_shape is None:                        # square: where is a time that increases?
        by_shape = "rows" if _increasing(a[0]) or not _increasing(a[:, 0]) else "columns"
    if named is None:
        orient = by_shape
    else:
        k = len(named)
        fits = [o for o, n in (("rows", r), ("columns", c)) if n == k]
        if not fits:
            n_sig = r if by_shape == "rows" else c
            raise InputError(
                f"{path}: --columns names {k} column(s), but matrix '{name}' "
                f"({shape_text(a.shape)}, time in {'row' if by_shape == 'rows' else 'column'} 0) "
                f"has {n_sig} {by_shape} (t and {n_sig - 1} signal(s))")
        orient = fits[0] if len(fits) == 1 else by_shape
    m = a if orient == "rows" else a.T          # m: one row per signal, row 0 = time
    where = f"matrix '{name}' ({'row' if orient == 'rows' else 'column'} 0)"
    if named is None:
        named = [("t", None)] + [(f"{name}_{j}", None) for j in range(1, m.shape[0])]
        named_by = "default"
    else:
        named_by = "columns"
        if named[0] is None or named[0][0] != "t":
            got = "-" if named[0] is None else named[0][0]
            raise InputError(f"{path}: --columns: the first entry names the time "
                              f"{'row' if orient == 'rows' else 'column'} 0 of matrix "
                              f"'{name}' and must be 't' (got '{got}')")
    t = m[0]
    _check_time(path, where, t)
    names, units, data = _finish(path, named[1:], t, m[1:].T, t_unit=named[0][1])
    meta.update(layout="matrix", variable=name, orientation=orient, named_by=named_by)
    return names, units, data


def _pick(path, variables, var, columns, meta):
    listing = ", ".join(f"{k} ({describe(v)})" for k, v in variables.items()) or \
        "the file holds no variables"
    if var is not None:
        if var not in variables:
            raise InputError(f"{path}: no variable '{var}' (variables: {listing})")
        v = variables[var]
        if var == "t" and _is_vector(v):
            return _layout_vectors(path, variables, columns, meta)
        if isinstance(v, Struct):
            return _layout_struct(path, var, v, columns, meta)
        if _is_matrix(v):
            return _layout_matrix(path, var, v, columns, meta)
        if isinstance(v, Num):
            if v.data.ndim > 2:
                raise InputError(f"{path}: variable '{var}' is {describe(v)}, an N-D array, "
                                  "not a log")
            raise InputError(f"{path}: variable '{var}' ({describe(v)}) is a single vector or "
                              "scalar, not a log (a matrix with time in row or column 0, a "
                              "structure with time, or vectors t, u1, … without --var)")
        raise InputError(f"{path}: variable '{var}' is {not_numbers(v)}")

    cands = [k for k, v in variables.items() if _is_matrix(v) or _is_log_struct(v)]
    has_t = "t" in variables and _is_vector(variables["t"])
    if "t" in variables and not has_t and not cands:
        _time_vector(path, "variable 't'", variables["t"])   # raises with the reason
    n = len(cands) + (1 if has_t else 0)
    if n == 0:
        if not any(isinstance(v, Num) for v in variables.values()):
            raise InputError(f"{path}: no numeric variable (variables: {listing})")
        vecs = [k for k, v in variables.items() if _is_vector(v)]
        if vecs:
            raise InputError(f"{path}: no time: vectors {', '.join(vecs)} but no vector 't' "
                              f"(variables: {listing})")
        raise InputError(f"{path}: no log in the file: no matrix, structure with time or "
                          f"vector 't' (variables: {listing})")
    if n > 1:
        opts = [f"{k} ({describe(variables[k])})" for k in cands]
        if has_t:
            opts.append("t (separate vectors)")
        raise InputError(f"{path}: several variables could be the log: {', '.join(opts)}; "
                          "pick one with --var NAME")
    if has_t:
        return _layout_vectors(path, variables, columns, meta)
    k = cands[0]
    v = variables[k]
    if isinstance(v, Struct):
        return _layout_struct(path, k, v, columns, meta)
    return _layout_matrix(path, k, v, columns, meta)


def read_mat(path, columns: str | Sequence[str] | None = None, var: str | None = None):
    """Read one log from a .mat file: ``(names, units, data, meta)`` (see module docs)."""
    path = str(path)
    fmt, header, compressed, variables = read_variables(path)
    label = "7" if compressed else fmt          # v7 = the v5 format with zlib-compressed elements
    meta: dict[str, Any] = {"format": f"MAT v{label}", "header": header,
                            "variables": {k: describe(v) for k, v in variables.items()}}
    if compressed is not None:
        meta["compressed"] = compressed
    names, units, data = _pick(path, variables, var, columns, meta)
    if data.shape[0] < 2:
        raise InputError(f"{path}: only {data.shape[0]} sample(s)")
    return names, units, data, meta
