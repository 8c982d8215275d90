"""Test helper: MATLAB v7.3 files as MATLAB writes them (HDF5 with MATLAB's 512-byte user
block: text header, version 0x0200, endian mark 'IM'; arrays stored transposed with a
``MATLAB_class`` attribute; structs as groups with ``MATLAB_fields``; cells as object
references into ``#refs#``; char as UTF-16 codes), so that heli-id's reader is tested on the
layout itself rather than on its own output."""

from __future__ import annotations

import datetime as _dt

import numpy as np

MAT73_VERSION = 0x0200

class MatString(str):
    """Write as a MATLAB ``string`` object (approximation: uint32 payload, MATLAB_class
    'string', MATLAB_object_decode 3; MATLAB itself also fills '#subsystem#')."""


def matlab_header(platform="GLNXA64", created: _dt.datetime | None = None,
                  version: int = MAT73_VERSION, text: str | None = None) -> bytes:
    """The 128 used bytes of MATLAB's user block: 116 text bytes padded with spaces, 8 bytes
    of subsystem offset (zeros), version (0x0200 for v7.3) and the endian mark 'IM'."""
    created = created or _dt.datetime(2024, 4, 16, 7, 38, 13)
    if text is None:
        text = (f"MATLAB 7.3 MAT-file, Platform: {platform}, Created on: "
                f"{created:%a %b %d %H:%M:%S %Y} HDF5 schema 1.00 .")
    t = text.encode("ascii")[:116].ljust(116, b" ")
    return t + bytes(8) + version.to_bytes(2, "little") + b"IM"


def _set_ascii(obj, name, text):
    import h5py
    raw = text.encode("ascii")
    tid = h5py.h5t.C_S1.copy()
    tid.set_size(max(1, len(raw)))
    tid.set_strpad(h5py.h5t.STR_NULLTERM)           # as in MATLAB's own files: size = len,
    space = h5py.h5s.create(h5py.h5s.SCALAR)        # no room for the NUL, scalar dataspace
    if name in obj.attrs:
        del obj.attrs[name]
    attr = h5py.h5a.create(obj.id, name.encode(), tid, space)
    attr.write(np.array(raw, dtype=f"S{max(1, len(raw))}"), mtype=tid)   # raw, no conversion


def _class_of(a: np.ndarray) -> str:
    if a.dtype.kind == "b":
        return "logical"
    return {"float64": "double", "float32": "single"}.get(a.dtype.name, a.dtype.name)


class _V73Writer:
    def __init__(self, f):
        self.f = f
        self.refs = None
        self.count = 0

    def _refs_group(self):
        if self.refs is None:
            self.refs = self.f.create_group("#refs#")
            d = self.refs.create_dataset("a", data=np.zeros(2, dtype=np.uint64))
            _set_ascii(d, "MATLAB_class", "canonical empty")
            d.attrs.create("MATLAB_empty", np.uint8(1))
        return self.refs

    def _ref_name(self):
        letters = "bcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
        i, s = self.count, ""
        self.count += 1
        while True:
            s = letters[i % len(letters)] + s
            i = i // len(letters) - 1
            if i < 0:
                return s

    def _store_ref(self, value):
        g = self._refs_group()
        name = self._ref_name()
        self.write(g, name, value)
        return g[name].ref

    def write(self, parent, name, value):
        import h5py
        if isinstance(value, dict):
            g = parent.create_group(name)
            _set_ascii(g, "MATLAB_class", "struct")
            self._fields_attr(g, list(value))
            for k, v in value.items():
                self.write(g, k, v)
                g[k].attrs.create("H5PATH", np.bytes_(g.name.encode()))
            return
        if isinstance(value, (list, tuple)) and value and all(isinstance(v, dict) for v in value):
            names = list(dict.fromkeys(k for v in value for k in v))
            g = parent.create_group(name)
            _set_ascii(g, "MATLAB_class", "struct")
            self._fields_attr(g, names)
            for k in names:                  # 1 x n struct array: (n, 1) references per field
                refs = np.array([[self._store_ref(v.get(k, np.zeros((0, 0))))]
                                 for v in value], dtype=h5py.ref_dtype)
                g.create_dataset(k, data=refs)
            return
        if isinstance(value, MatString):
            codes = np.frombuffer(str(value).encode("utf-16-le"), dtype="<u2").astype(np.uint32)
            d = parent.create_dataset(name, data=codes.reshape(-1, 1))
            _set_ascii(d, "MATLAB_class", "string")
            d.attrs.create("MATLAB_object_decode", np.int32(3))
            return
        if isinstance(value, str):
            if value == "":
                return self._empty(parent, name, "char", (0, 0))
            codes = np.frombuffer(value.encode("utf-16-le"), dtype="<u2")
            d = parent.create_dataset(name, data=codes.reshape(-1, 1))   # 1 x N -> (N, 1)
            _set_ascii(d, "MATLAB_class", "char")
            d.attrs.create("MATLAB_int_decode", np.int32(2))
            return
        if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.dtype == object):
            items = np.empty((1, len(value)), dtype=object) if not isinstance(value, np.ndarray) \
                else np.atleast_2d(value)
            if not isinstance(value, np.ndarray):
                for j, v in enumerate(value):
                    items[0, j] = v
            if items.size == 0:
                return self._empty(parent, name, "cell", (0, 0))
            refs = np.empty(items.shape, dtype=h5py.ref_dtype)
            for idx in np.ndindex(items.shape):
                refs[idx] = self._store_ref(items[idx])
            d = parent.create_dataset(name, data=refs.T)
            _set_ascii(d, "MATLAB_class", "cell")
            return
        a = np.asarray(value)
        if a.dtype.kind in "US":                 # char matrix: one string per row
            rows = [str(s) for s in a.ravel()]
            width = max(len(s) for s in rows)
            codes = np.array([[ord(ch) for ch in s.ljust(width)] for s in rows], dtype="<u2")
            d = parent.create_dataset(name, data=codes.T)
            _set_ascii(d, "MATLAB_class", "char")
            d.attrs.create("MATLAB_int_decode", np.int32(2))
            return
        if a.ndim == 0:
            a = a.reshape(1, 1)
        elif a.ndim == 1:
            a = a.reshape(-1, 1)                 # a 1-D array is written as a column n x 1
        cls = _class_of(a)
        if a.size == 0:
            return self._empty(parent, name, cls, a.shape)
        data = a.astype(np.uint8) if a.dtype.kind == "b" else a
        d = parent.create_dataset(name, data=np.ascontiguousarray(data.T))  # m x n -> (n, m)
        _set_ascii(d, "MATLAB_class", cls)
        if cls == "logical":
            d.attrs.create("MATLAB_int_decode", np.int32(1))

    def _empty(self, parent, name, cls, dims):
        d = parent.create_dataset(name, data=np.asarray(dims, dtype=np.uint64))
        _set_ascii(d, "MATLAB_class", cls)
        d.attrs.create("MATLAB_empty", np.uint8(1))

    @staticmethod
    def _fields_attr(g, names):
        import h5py
        vl = h5py.vlen_dtype(np.dtype("S1"))
        arr = np.empty(len(names), dtype=object)
        for i, n in enumerate(names):
            arr[i] = np.array([c.encode("ascii") for c in n], dtype="S1")
        g.attrs.create("MATLAB_fields", arr, dtype=vl)


def write_v73(path, variables: dict, *, platform="GLNXA64", created=None,
              header: bytes | None = None) -> None:
    """Write ``variables`` (name -> numpy array / scalar / str / list (cell) / dict (struct)
    / list of dicts (1 x n struct array) / MatString) as MATLAB writes a v7.3 MAT file."""
    import h5py
    with h5py.File(path, "w", userblock_size=512) as f:
        w = _V73Writer(f)
        for k, v in variables.items():
            w.write(f, k, v)
    with open(path, "r+b") as fh:
        fh.write(header if header is not None else matlab_header(platform, created))
