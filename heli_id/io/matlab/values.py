"""The neutral value model of a .mat file (MATLAB orientation) and its two readers:
scipy for v4-v7, h5py for v7.3 (see :mod:`heli_id.io.matlab`)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from heli_id.errors import InputError
from heli_id.io.record import HDF5_SIGNATURE, read_bytes

MAT5_VERSION = 0x0100
MAT73_VERSION = 0x0200

SIGNAL_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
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


def shape_text(shape) -> str:
    return "×".join(str(int(s)) for s in shape)


def describe(v) -> str:
    """``double 3×30001``, ``struct 1×1 (time, signals)``, ``char 1×5``, ``cell 1×2``."""
    if isinstance(v, Num):
        return f"{v.cls} {shape_text(v.data.shape)}"
    if isinstance(v, Struct):
        return f"struct 1×1 ({', '.join(v.fields) or 'no fields'})"
    if isinstance(v, StructArray):
        return f"struct {shape_text(v.shape)}"
    if isinstance(v, Cell):
        return f"cell {shape_text(v.items.shape)}"
    if isinstance(v, Char):
        return f"char {shape_text(v.shape)}"
    return f"{v.cls} {shape_text(v.shape)}".strip()      # shape unknown for objects


def not_numbers(v) -> str:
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


def read_variables(path: str):
    """(format, header text, compressed, {name: neutral value}) of a .mat file."""
    head = read_bytes(path, 520)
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
