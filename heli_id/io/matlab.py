"""MATLAB ``.mat`` logs as the rigs' own software writes them (Simulink, QUARC, Real Time
Toolbox), read into records (``interface.md``; the MATLAB-logs issue).

The format is recognised by the file's header, never by its name: v7.3 is HDF5 behind MATLAB's
512-byte user block (read with h5py: arrays stored transposed, ``MATLAB_class`` attributes,
structs as groups, cells as references into ``#refs#``, text as UTF-16 codes); v4-v7 are read
with ``scipy.io.loadmat`` (version 0x0100 and the endian mark at bytes 124-128: QUARC writes
``MAT-file v.5`` where MATLAB writes ``MATLAB 5.0 MAT-file …``, so the text is not trusted).
Both readers give one neutral value model in MATLAB orientation, from which one layout is
taken:

- separate vectors named like signals, the time vector named ``t``;
- a Simulink *structure with time* (``time``, ``signals.values`` n×k, optional
  ``signals.label``; a Scope's 1×P ``signals`` struct array joined in order): ``--columns``
  names the columns of ``signals.values``; labels that are valid signal names name them
  without it;
- a matrix with time in row 0 (QUARC "To File": one row per signal) or in column 0:
  ``--columns t,a,b`` names its rows (or columns), ``-`` skips one.

``--columns`` entries may carry a unit in brackets as CSV headers do (``"elev [deg]"``);
``--var NAME`` picks a variable when several could be the log (the message lists them).
Numeric scalars and short texts beside separate vectors become metadata. Every refusal is one
line naming the file and what is wrong.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.units import split_name_unit

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
MAT5_VERSION = 0x0100
MAT73_VERSION = 0x0200

_SIGNAL_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                    "int64", "uint64", "logical"}


# --------------------------------------------------------------------------------------
# neutral value model (MATLAB orientation)

@dataclass
class Num:
    data: np.ndarray            # float64, ndim >= 2, MATLAB shape
    cls: str = "double"


@dataclass
class Struct:                   # a 1x1 struct
    fields: dict


@dataclass
class StructArray:              # any other struct size; elements in MATLAB linear order
    elements: list
    shape: tuple
    names: list = field(default_factory=list)


@dataclass
class Cell:
    items: np.ndarray           # object array in MATLAB shape


@dataclass
class Char:
    rows: list                  # one string per row
    shape: tuple


@dataclass
class Other:
    cls: str
    shape: tuple = ()


def _shape_text(shape) -> str:
    return "×".join(str(int(s)) for s in shape)


def describe(v) -> str:
    """``double 3×30001``, ``struct 1×1 (time, signals)``, ``char 1×5``, ``cell 1×2``."""
    if isinstance(v, Num):
        return f"{v.cls} {_shape_text(v.data.shape)}"
    if isinstance(v, Struct):
        return f"struct 1×1 ({', '.join(v.fields) or 'no fields'})"
    if isinstance(v, StructArray):
        return f"struct {_shape_text(v.shape)}"
    if isinstance(v, Cell):
        return f"cell {_shape_text(v.items.shape)}"
    if isinstance(v, Char):
        return f"char {_shape_text(v.shape)}"
    return f"{v.cls} {_shape_text(v.shape)}".strip()      # shape unknown for objects


def _not_numbers(v) -> str:
    """Why ``v`` is not numbers, for a message."""
    if isinstance(v, Cell):
        return f"a MATLAB cell array ({describe(v)}), not numbers"
    if isinstance(v, Char):
        return f"MATLAB char text ({describe(v)}), not numbers"
    if isinstance(v, (Struct, StructArray)):
        return f"a MATLAB struct ({describe(v)}), not numbers"
    if isinstance(v, Other):
        if v.cls == "string":
            return f"a MATLAB string array ({describe(v)}), not numbers"
        return f"MATLAB class '{v.cls}' ({describe(v)}), not numbers"
    return "not numbers"


# --------------------------------------------------------------------------------------
# format detection

def mat_format(head: bytes) -> str | None:
    """'7.3', '5' or '4' from the first 520 bytes of a file, else None."""
    if len(head) >= 520 and head[512:520] == HDF5_SIGNATURE:
        return "7.3"
    if len(head) >= 128 and head[126:128] in (b"IM", b"MI"):
        order = "little" if head[126:128] == b"IM" else "big"
        ver = int.from_bytes(head[124:126], order)
        if ver == MAT5_VERSION:
            return "5"
        if ver == MAT73_VERSION:
            return "7.3?"          # claims v7.3 but has no HDF5 superblock at 512
    if len(head) >= 20:
        for order in ("<", ">"):
            mopt, mrows, ncols, imagf, namlen = np.frombuffer(head[:20], dtype=order + "i4")
            m, o, p, t = mopt // 1000, (mopt // 100) % 10, (mopt // 10) % 10, mopt % 10
            if (0 <= mopt < 5000 and m in (0, 1) and o == 0 and p <= 5 and t <= 2
                    and mrows >= 0 and ncols >= 0 and imagf in (0, 1) and 0 < namlen <= 64):
                if (m == 0) == (order == "<"):
                    return "4"
    return None


def _header_text(head: bytes) -> str:
    return head[:116].decode("latin-1").rstrip(" \x00")


# --------------------------------------------------------------------------------------
# v4-v7 through scipy.io.loadmat

def _from_scipy(x):
    import scipy.sparse
    from scipy.io import matlab as sm

    if scipy.sparse.issparse(x):
        return Other("sparse", x.shape)
    if isinstance(x, getattr(sm, "MatlabFunction", ())):
        return Other("function_handle", np.shape(x))
    if isinstance(x, getattr(sm, "MatlabOpaque", ())):
        # MCOS objects saved with -v7: string, datetime, table, timeseries, ...
        try:
            cls = x[0]["s2"].item()
            cls = cls.decode() if isinstance(cls, bytes) else str(cls)
        except Exception:
            cls = "opaque object"
        return Other(cls, np.shape(x))
    if isinstance(x, getattr(sm, "MatlabObject", ())):
        return Other(getattr(x, "classname", "object"), x.shape)
    if isinstance(x, np.ndarray):
        if x.dtype.names is not None:                       # struct
            names = list(x.dtype.names)
            elems = [{n: _from_scipy(e[n]) for n in names} for e in x.ravel(order="F")]
            if x.size == 1:
                return Struct(elems[0])
            return StructArray(elems, x.shape, names)
        if x.dtype.kind in "US":                           # char (chars_as_strings=False)
            a = np.atleast_2d(x)
            rows = ["".join(str(c) for c in r) for r in a.reshape(a.shape[0], -1)] if a.size else []
            return Char(rows, x.shape if x.ndim >= 2 else (1, x.size))
        if x.dtype.kind == "O":                            # cell
            items = np.empty(x.shape, dtype=object)
            for idx in np.ndindex(x.shape):
                items[idx] = _from_scipy(x[idx])
            return Cell(items)
        if x.dtype.kind == "c":
            return Other("complex double", x.shape)
        if x.dtype.kind in "biuf":
            cls = "logical" if x.dtype.kind == "b" else {"f8": "double", "f4": "single"}.get(
                x.dtype.str[1:], x.dtype.name)
            return Num(np.atleast_2d(np.asarray(x, dtype=np.float64)), cls)
        return Other(str(x.dtype), x.shape)
    if isinstance(x, (int, float, bool, np.number)):
        return Num(np.atleast_2d(np.float64(x)))
    if isinstance(x, str):
        return Char([x], (1, len(x)))
    return Other(type(x).__name__)


def _read_scipy(path: str) -> dict:
    import scipy.io
    try:
        # mat_dtype=True: the MATLAB class, not the storage type (MATLAB stores an
        # integer-valued double such as signals.dimensions = 3 as miUINT8)
        m = scipy.io.loadmat(path, squeeze_me=False, struct_as_record=True,
                             chars_as_strings=False, mat_dtype=True)
    except NotImplementedError as e:   # v7.3: we detect by header, so this is unexpected
        raise InputError(f"{path}: {e}") from None
    except Exception as e:
        raise InputError(f"{path}: cannot read the MAT file ({type(e).__name__}: {e})") from None
    return {k: _from_scipy(v) for k, v in m.items() if not k.startswith("__")}


# --------------------------------------------------------------------------------------
# v7.3 through h5py

def _attr_text(obj, name):
    v = obj.attrs.get(name)
    if v is None:
        return None
    if isinstance(v, np.ndarray):
        v = v.item() if v.size == 1 else v.tobytes()
    return v.decode("ascii", "replace") if isinstance(v, (bytes, np.bytes_)) else str(v)


def _attr_true(obj, name) -> bool:
    v = obj.attrs.get(name)
    try:
        return bool(np.asarray(v).ravel()[0]) if v is not None else False
    except Exception:
        return False


def _field_order(group) -> list:
    names = [k for k in group.keys() if not k.startswith("#")]
    raw = group.attrs.get("MATLAB_fields")
    if raw is None:
        return names
    try:
        order = [b"".join(np.asarray(x, dtype="S1").tolist()).decode() for x in raw]
    except Exception:
        return names
    return [k for k in order if k in names] + [k for k in names if k not in order]


def _from_h5(f, obj):
    import h5py

    cls = _attr_text(obj, "MATLAB_class")
    if isinstance(obj, h5py.Group):
        if cls not in (None, "struct"):
            return Other(cls)
        names = _field_order(obj)
        if _attr_true(obj, "MATLAB_empty"):
            return StructArray([], (0, 0), names)
        kids = {k: obj[k] for k in names}
        # a struct array: every field is a dataset of references without MATLAB_class
        if kids and all(isinstance(c, h5py.Dataset) and c.dtype == h5py.ref_dtype
                        and "MATLAB_class" not in c.attrs for c in kids.values()):
            refs = {k: np.asarray(c[()]).T for k, c in kids.items()}
            shape = next(iter(refs.values())).shape
            elems = [{k: _from_h5(f, f[refs[k].ravel(order="F")[i]]) for k in names}
                     for i in range(int(np.prod(shape)))]
            return StructArray(elems, shape, names)
        return Struct({k: _from_h5(f, c) for k, c in kids.items()})

    if not isinstance(obj, h5py.Dataset):
        return Other("link")
    if _attr_true(obj, "MATLAB_empty"):        # the data holds the MATLAB dimensions
        dims = tuple(int(d) for d in np.asarray(obj[()]).ravel())
        if cls == "char":
            return Char([], dims)
        if cls == "cell":
            return Cell(np.empty(dims if 0 in dims else (0, 0), dtype=object))
        if cls == "struct":
            return StructArray([], dims)
        if cls in _NUMERIC_CLASSES or cls is None:
            return Num(np.zeros(dims if 0 in dims else (0, 0)), cls or "double")
        return Other(cls, dims)
    shape = tuple(reversed(obj.shape))          # MATLAB m x n is stored as (n, m)
    if "MATLAB_object_decode" in obj.attrs or cls in ("string", "function_handle"):
        return Other(cls or "object", shape if cls != "string" else ())
    dt = obj.dtype
    if cls == "cell" or dt == h5py.ref_dtype:
        refs = np.asarray(obj[()]).T
        items = np.empty(refs.shape, dtype=object)
        for idx in np.ndindex(refs.shape):
            items[idx] = _from_h5(f, f[refs[idx]])
        return Cell(items)
    if cls == "char":
        codes = np.asarray(obj[()]).T
        codes = np.atleast_2d(codes)
        rows = [np.asarray(r, dtype="<u2").tobytes().decode("utf-16-le", "replace")
                for r in codes.reshape(codes.shape[0], -1)]
        return Char(rows, codes.shape)
    if dt.names is not None:                    # MATLAB complex: compound (real, imag)
        return Other(f"complex {cls or 'double'}", shape)
    if cls is not None and cls not in _NUMERIC_CLASSES:
        return Other(cls, shape)
    if dt.kind not in "biuf":
        return Other(str(dt), shape)
    a = np.asarray(obj[()], dtype=np.float64).T
    return Num(np.atleast_2d(a) if a.ndim < 2 else a, cls or "double")


def _read_h5(path: str) -> dict:
    import h5py
    try:
        with h5py.File(path, "r") as f:
            return {k: _from_h5(f, f[k]) for k in f.keys() if not k.startswith("#")}
    except InputError:
        raise
    except Exception as e:
        raise InputError(f"{path}: cannot read the v7.3 (HDF5) MAT file "
                          f"({type(e).__name__}: {e})") from None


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
        if not _SIGNAL_NAME.match(name):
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
        if not _SIGNAL_NAME.match(name):
            return None, f"label {s!r} is not a signal name"
        out.append((name, unit))
    return out, None


def _numeric(path, where, v) -> np.ndarray:
    if not isinstance(v, Num):
        raise InputError(f"{path}: {where} is {_not_numbers(v)}")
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
        raise InputError(f"{path}: {where} field 'signals' is {_not_numbers(sig)}"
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
            raise InputError(f"{path}: {w} is {_shape_text(a.shape)} (a matrix-valued "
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
                              f"({_shape_text(values.shape)}; time comes from 'time')")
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
                f"({_shape_text(a.shape)}, time in {'row' if by_shape == 'rows' else 'column'} 0) "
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
        raise InputError(f"{path}: variable '{var}' is {_not_numbers(v)}")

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


def read_variables(path: str):
    """(format, header text, compressed, {name: neutral value}) of a .mat file."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(520)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a data file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    fmt = mat_format(head)
    if fmt is None:
        if head[:8] == HDF5_SIGNATURE:
            raise InputError(f"{path}: an HDF5 file without MATLAB's 512-byte header, not a "
                              ".mat file (read it as HDF5)")
        raise InputError(f"{path}: not a MATLAB .mat file (no v5/v7.3 header, not v4)")
    if fmt == "7.3?":
        raise InputError(f"{path}: header says MAT v7.3 but there is no HDF5 data at "
                          "byte 512 (truncated or damaged file)")
    compressed = None
    if fmt == "5" and len(head) >= 132:
        order = "little" if head[126:128] == b"IM" else "big"
        tag = int.from_bytes(head[128:132], order)
        compressed = (tag & 0xFFFF if tag >> 16 else tag) == 15     # miCOMPRESSED
    variables = _read_h5(path) if fmt == "7.3" else _read_scipy(path)
    header = _header_text(head) if fmt in ("5", "7.3") else ""
    return fmt, header, compressed, variables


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




# --------------------------------------------------------------------------------------
# records

def is_mat(head: bytes) -> bool:
    """Whether the first 520 bytes of a file are those of a MAT file (any version)."""
    return mat_format(head) is not None


def load_mat(path: str, data: bytes, columns=None, var: str | None = None):
    """The record of a .mat log: columns in canonical units (a unit given in ``--columns``
    converted like a CSV header's), the scalars and texts beside vectors as metadata."""
    from heli_id.io.records import Record, check_time, sha256_hex
    from heli_id.io.units import factor

    names, units, values, meta = read_mat(path, columns, var)
    cols, stated = {}, []
    for j, (name, unit) in enumerate(zip(names, units)):
        try:
            f = factor(name, unit)
        except ValueError as e:
            raise InputError(f"{path}: --columns '{name} [{unit}]': {e}") from None
        cols[name] = values[:, j] * f
        if unit:
            stated.append((name, unit))
    md = {k: v for k, v in {**meta.get("values", {}), **meta.get("text", {})}.items()
          if k not in cols}
    md["mat_layout"] = f"{meta['format']}, {meta['layout']}" + (
        f" '{meta['variable']}'" if meta.get("variable") else "")
    md["mat_columns_named_by"] = meta["named_by"]
    rec = Record(path=path, columns=cols, meta=md, sha256=sha256_hex(data), stated=tuple(stated))
    check_time(rec)
    return rec
