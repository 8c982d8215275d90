"""HDF5 records (``interface.md``): a run is a group whose 1-D datasets of equal length are
named like CSV columns (a unit in brackets, or a ``unit`` attribute); its attributes are
metadata. The root is the run when it holds ``t`` (or the experiment's table columns);
otherwise every such group is a run, in creation (or name) order, chosen with ``--run``."""

from __future__ import annotations

import io
from typing import Any, Iterable, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.record import Record, check_time, metadata_entry, sha256_hex
from heli_id.io.units import factor, split_name_unit


def _datasets(group) -> dict[str, Any]:
    import h5py

    return {k: v for k, v in group.items() if isinstance(v, h5py.Dataset) and v.ndim == 1}


def _metadata(group, label: str) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    for k, v in group.attrs.items():
        if isinstance(v, bytes):
            v = v.decode()
        if isinstance(v, np.generic):
            v = v.item()
        key, val = metadata_entry(f"{label}: attribute", k, v if isinstance(v, str) else str(v))
        meta[key] = val
    return meta


def _column(label: str, key: str, ds, categorical: set[str]):
    """(name, float array in canonical units | list of text, the unit stated or "")."""
    try:
        name, unit = split_name_unit(key)
    except ValueError as e:
        raise InputError(f"{label}: dataset {key!r}: {e}") from None
    if unit is None and "unit" in ds.attrs:
        u = ds.attrs["unit"]
        unit = u.decode() if isinstance(u, bytes) else str(u)
    arr = ds[()]
    if arr.dtype.kind in "SUO":
        if name in categorical:
            return name, [a.decode() if isinstance(a, bytes) else str(a) for a in arr], ""
        raise InputError(f"{label}: column '{name}' is not numeric")
    if arr.dtype.kind not in "biuf":
        raise InputError(f"{label}: column '{name}' is not numeric")
    try:
        f = factor(name, unit)
    except ValueError as e:
        raise InputError(f"{label}: column '{key}': {e}") from None
    return name, np.asarray(arr, float) * f, unit or ""


def _record(path: str, digest: str, group, name: str | None, categorical: set[str]) -> Record:
    label = f"{path}:{name}" if name else path
    cols: dict[str, np.ndarray] = {}
    text: dict[str, list[str]] = {}
    lengths, stated = set(), []
    for key, ds in _datasets(group).items():
        col, values, unit = _column(label, key, ds, categorical)
        if unit:
            stated.append((col, unit))
        if col in cols or col in text:
            raise InputError(f"{label}: duplicate column '{col}'")
        lengths.add(len(values))
        (text if isinstance(values, list) else cols)[col] = values
    if len(lengths) > 1:
        raise InputError(f"{label}: datasets have different lengths {sorted(lengths)}")
    rec = Record(path=path, columns=cols, meta=_metadata(group, label), text=text, sha256=digest,
                 run=name, stated=tuple(stated))
    check_time(rec)
    return rec


def _runs(fh) -> list[tuple[str, Any]]:
    import h5py

    groups: list[tuple[str, Any]] = []

    def visit(name, obj):
        if isinstance(obj, h5py.Group) and _datasets(obj):
            groups.append((name, obj))
    fh.visititems(visit)
    return groups


def load_hdf5(path: str, data: bytes, run: str | Sequence[str] | None = None,
              table_columns: Iterable[str] = (), categorical: Iterable[str] = ()) -> list[Record]:
    """Runs of an HDF5 file (see the module docstring); ``run`` picks one or several, by
    their path in the file or its last part, in the order given."""
    import h5py

    digest = sha256_hex(data)
    cat = set(categorical)
    try:
        fh = h5py.File(io.BytesIO(data), "r")
    except OSError as e:
        raise InputError(f"{path}: not a readable HDF5 file ({e})") from None
    with fh:
        root = _datasets(fh)
        tc = list(table_columns)
        wanted = [run] if isinstance(run, str) else list(run or [])
        if "t" in root or (tc and all(c in root for c in tc)):
            if wanted:
                raise InputError(f"{path}: --run {wanted[0]}: the file's root is its only run")
            return [_record(path, digest, fh, None, cat)]
        groups = _runs(fh)
        if not groups:
            raise InputError(f"{path}: no run found (no group of 1-D datasets)")
        if not wanted:
            return [_record(path, digest, g, name, cat) for name, g in groups]
        out = []
        for want in wanted:
            hit = [(n, g) for n, g in groups if n == want or n.rsplit("/", 1)[-1] == want]
            if not hit:
                raise InputError(f"{path}: no run named {want!r} (runs: "
                                 f"{', '.join(n for n, _ in groups)})")
            out.extend(_record(path, digest, g, n, cat) for n, g in hit)
        return out
