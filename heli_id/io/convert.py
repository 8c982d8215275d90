"""``heli-id convert``: logs that share a time vector joined into one record (QUARC writes one
.mat file per scope), written as CSV or HDF5 in the interface's convention.

Each source is ``FILE`` or ``FILE:COLUMNS`` (the ``--columns`` of that file: ``t,-,pitch``).
Their time vectors must agree (same length, values equal to rounding: 1e-9 of the span); logs
on different grids are refused rather than interpolated silently, and ``--resample TS`` is
the explicit way to put them on one grid (linear interpolation over the span they share; at
most :data:`MAX_UPSAMPLING` times the samples of the longest log).
Column names must be unique across the sources. ``--set`` adds metadata. Nothing is left
out silently: every variable or dataset of a source that is not written (another length than
the time vector, not one-dimensional, not numeric) is named with the reason
(:func:`left_out`).
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.record import Record
from heli_id.io.load import load_records


def parse_source(text: str) -> tuple[str, str | None]:
    """``FILE`` or ``FILE:COLUMNS``: the last ':' splits when the part before it is a file
    (a drive letter or a ':' in a file name stays part of the name)."""
    if os.path.exists(text) or ":" not in text:
        return text, None
    path, cols = text.rsplit(":", 1)
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    return path, cols


def _is_hdf5(path: str) -> bool:
    """Whether the file starts with HDF5's signature (its first 8 bytes read)."""
    from heli_id.io.record import HDF5_SIGNATURE

    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            return f.read(8) == HDF5_SIGNATURE
    except OSError:
        return False                       # load_records says why, in one line


def _read(sources: Sequence[str], var: str | None, run: str | None = None) -> list[Record]:
    """One record per source; ``run`` (``--run NAME``) picks the run of every HDF5 source
    that holds several."""
    recs, paths = [], [parse_source(src) for src in sources]
    hdf5 = [_is_hdf5(p) for p, _ in paths]
    if run is not None and not any(hdf5):
        raise InputError(f"--run {run}: names an HDF5 run; none of the sources is an HDF5 file")
    for (path, cols), h5 in zip(paths, hdf5):
        got = load_records(path, columns=cols, var=var)
        if h5 and run is not None and len(got) > 1:     # --run picks among several runs
            got = [r for r in got if r.run == run] or \
                load_records(path, columns=cols, var=var, run=run)    # which says why not
        if len(got) != 1:
            names = ", ".join(r.run or "?" for r in got)
            raise InputError(f"{path}: holds {len(got)} runs ({names}): convert takes one "
                             "record per file: choose one with --run NAME")
        recs.append(got[0])
    return recs


def _same_time(recs: list[Record]) -> np.ndarray:
    t0 = recs[0].signal("t")
    for r in recs[1:]:
        t = r.signal("t")
        if t.size != t0.size:
            raise InputError(f"{r.label}: {t.size} samples, {recs[0].label} has {t0.size}: the "
                             "time vectors differ; put them on one grid with --resample TS")
        tol = 1e-9 * max(float(np.ptp(t0)), 1e-12) + 1e-12
        bad = np.flatnonzero(np.abs(t - t0) > tol)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{r.label}: its time {t[i]:.9g} s at sample {i} differs from "
                             f"{recs[0].label}'s {t0[i]:.9g} s: put them on one grid with "
                             "--resample TS")
    return t0


#: --resample makes at most this many times the samples of the longest log it joins (a log
#: on a grid ten times finer than it was logged on already holds nine interpolated samples in
#: ten; past it, a typo in TS: --resample 1e-9 for 1e-3 asks for hundreds of GiB)
MAX_UPSAMPLING = 10


def _resampled(recs: list[Record], ts: float) -> tuple[np.ndarray, list[dict]]:
    try:
        ts = float(ts)
    except (TypeError, ValueError):
        raise InputError(f"--resample {ts!r}: not a number; give a finite sample time in "
                         "seconds, > 0 (e.g. --resample 0.01)") from None
    if not (np.isfinite(ts) and ts > 0):
        raise InputError(f"--resample {ts:g}: not a sample time; give a finite sample time "
                         "in seconds, > 0 (e.g. --resample 0.01)")
    lo = max(float(r.signal("t")[0]) for r in recs)
    hi = min(float(r.signal("t")[-1]) for r in recs)
    if hi <= lo:
        raise InputError("the logs share no stretch of time to resample onto")
    if hi - lo < ts:
        raise InputError(f"--resample {ts:g} s is longer than the {hi - lo:g} s the logs share: "
                         f"give a finite sample time in seconds, > 0 and at most {hi - lo:g} s")
    n = np.floor((hi - lo) / ts + 1e-9) + 1
    most = max(r.signal("t").size for r in recs)
    if n > MAX_UPSAMPLING * most:
        raise InputError(f"--resample {ts:g} s puts the logs' shared {hi - lo:g} s on {n:.3g} "
                         f"samples, more than {MAX_UPSAMPLING}× the {most} of the longest log: "
                         "interpolation adds no information; give a sample time of at least "
                         f"{(hi - lo) / (MAX_UPSAMPLING * most - 1):.3g} s")
    t = lo + ts * np.arange(int(n))
    return t, [{k: np.interp(t, r.signal("t"), r.signal(k)) for k in r.columns if k != "t"}
               for r in recs]


def join(sources: Sequence[str], *, resample: float | None = None, var: str | None = None,
         sets: Mapping[str, Any] | None = None,
         run: str | None = None) -> tuple[dict[str, np.ndarray], dict, list]:
    """(columns in canonical units with their header names, metadata, the records read)."""
    recs = _read(sources, var, run)
    if resample is None:
        t = _same_time(recs)
        parts = [{k: r.signal(k) for k in r.columns if k != "t"} for r in recs]
    else:
        t, parts = _resampled(recs, resample)
    cols: dict[str, np.ndarray] = {"t [s]": t}
    seen = {"t": recs[0].label}
    for r, part in zip(recs, parts):
        for k, v in part.items():
            if k in seen:
                raise InputError(f"{r.label}: column '{k}' is also in {seen[k]}: name them "
                                 "apart with FILE:COLUMNS")
            seen[k] = r.label
            unit = r.unit(k)
            cols[f"{k} [{unit}]" if unit != "1" else k] = v
    meta = {"source": "heli-id convert " + " ".join(sources)
            + (f" --run {run}" if run is not None else "")}
    for r in recs:
        meta.update({k: v for k, v in r.meta.items() if not k.startswith("mat_")})
    meta.update(dict(sets or {}))
    return cols, meta, recs


def _left_out_mat(rec: Record, var: str | None, cols: str | None) -> dict[str, str]:
    from heli_id.io.matlab import read_mat

    return dict(read_mat(rec.path, cols, var)[3].get("skipped") or {})


def _left_out_h5(rec: Record) -> dict[str, str]:
    import h5py

    out: dict[str, str] = {}
    with h5py.File(rec.path, "r") as fh:
        group = fh[rec.run] if rec.run else fh
        n = len(rec.columns.get("t", ()))
        for k, v in group.items():
            name = k.split("[", 1)[0].strip()
            if not isinstance(v, h5py.Dataset) or name in rec.columns or name in rec.text:
                continue
            if v.ndim != 1:
                out[name] = f"{v.ndim}-D, shape {v.shape}: a column is one-dimensional"
            elif n and v.shape[0] != n:
                out[name] = f"{v.shape[0]} samples, t has {n}"
            else:
                out[name] = "not read as a column"
    return out


def left_out(sources: Sequence[str], recs: Sequence[Record], var: str | None = None) -> list[str]:
    """Each variable or dataset of the sources not written, with why: ``"u1 (x.mat: 50
    samples, t has 3000)"``."""
    out = []
    for src, rec in zip(sources, recs):
        path, cols = parse_source(src)
        if "mat_layout" in rec.meta:
            skipped = _left_out_mat(rec, var, cols)
        elif path.lower().endswith((".h5", ".hdf5")) or rec.run:
            skipped = _left_out_h5(rec)
        else:
            skipped = {}
        out += [f"{k} ({path}: {why})" for k, why in skipped.items()]
    return out


def write(path: str, cols: dict[str, np.ndarray], meta: dict) -> None:
    """CSV (``.csv``) or HDF5 (``.h5``/``.hdf5``), atomically."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".csv":
        from heli_id.io.csv import write_csv

        write_csv(path, cols, meta, precision=None)    # every double read back exactly
        return
    if ext not in (".h5", ".hdf5"):
        raise InputError(f"{path}: write .csv or .h5")
    import h5py

    from heli_id.io.atomic import atomic_path

    from heli_id.io.units import split_name_unit

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h:
            for k, v in meta.items():
                h.attrs[k] = v
            for label, v in cols.items():       # "rad/s" would make a group: an attribute
                name, unit = split_name_unit(label)
                h[name] = np.asarray(v, float)
                if unit:
                    h[name].attrs["unit"] = unit
