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

from heli_id.errors import InputError
from heli_id.io.matlab.layouts import read_mat
from heli_id.io.matlab.values import (MAT5_VERSION, MAT73_VERSION, describe, mat_format,
                                      read_variables)
from heli_id.io.record import Record, check_time, sha256_hex
from heli_id.io.units import factor

__all__ = ["MAT5_VERSION", "MAT73_VERSION", "describe", "is_mat", "load_mat", "mat_format",
           "read_mat", "read_variables"]


def is_mat(head: bytes) -> bool:
    """Whether the first 520 bytes of a file are those of a MAT file (any version)."""
    return mat_format(head) is not None


def load_mat(path: str, data: bytes, columns=None, var: str | None = None):
    """The record of a .mat log: columns in canonical units (a unit given in ``--columns``
    converted like a CSV header's), the scalars and texts beside vectors as metadata."""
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
