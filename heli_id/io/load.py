"""load_records, check_plausible:
split out of :mod:`heli_id.io.csv` (issue 26)."""

from __future__ import annotations

import os
from typing import Any, Iterable, Mapping

from heli_id.errors import InputError
from heli_id.io.record import HDF5_SIGNATURE, Record
from heli_id.io.units import implausible
from heli_id.io.csv import check_magnitude, load_csv, read_bytes


def load_records(path: str | os.PathLike, *, run: str | Iterable[str] | None = None,
                 overrides: Mapping[str, Any] | None = None, categorical: Iterable[str] = (),
                 table_columns: Iterable[str] = (), columns=None,
                 var: str | None = None) -> list[Record]:
    """Every run in ``path`` (CSV: one; HDF5: see :func:`load_hdf5`), with ``--set``
    overrides applied to the metadata."""
    path = os.fspath(path)
    data = read_bytes(path)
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
