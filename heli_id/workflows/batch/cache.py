"""The batch runner's reuse cache, as data only.

One folder per run, ``OUT/RIG/runs/NAME/``: ``entry.json`` (the reuse key, the package version,
the run's parameters, matrices, diagnostics, warnings, notes, tables, provenance and the
figures' labels) and ``arrays.npz`` (the figures' data), written atomically, the arrays last
read with ``allow_pickle=False``. Nothing in an output folder is executed or unpickled: lab
output folders live on shared drives, where anyone who can write there could otherwise make
the next batch run code as the person running it. An entry that is missing, corrupt,
tampered with (the SHA-256 of its key, its JSON and its arrays together is in the JSON: an
edited value, error or array does not match it), from another version of heli-id or for
other inputs is not used: the run is redone, and the reason is returned for one warning line.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from typing import Any

import numpy as np

from heli_id.errors import InputError
from heli_id.io.atomic import inside, read_nofollow, write_bytes, write_text
from heli_id.experiments.outcome import ExperimentResult, Outcome
from heli_id.io.params import Parameter, ParameterSet

FORMAT = "heli-id run cache"
SCHEMA = 2            # 2: the whole entry hashed with its key (entry_sha256)
MAX_ENTRY_BYTES = 64 * 2**20      # entry.json: results and labels, the arrays apart
MAX_ARRAYS_BYTES = 2**30          # arrays.npz: the figures' data


class CacheMiss(Exception):
    """Why an entry cannot be used (one line)."""


def _plain(obj: Any) -> Any:
    """JSON-ready: numpy to Python, non-finite floats as strings, None kept (null)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def _figures_out(figures, arrays: dict[str, np.ndarray]) -> list[dict]:
    out = []
    for f in figures:
        series = []
        for s in f.series:
            refs = {}
            for part in ("x", "y", "yerr"):
                v = getattr(s, part)
                if v is None:
                    refs[part] = None
                    continue
                key = f"a{len(arrays)}"
                arrays[key] = np.asarray(v, float)
                refs[part] = key
            series.append({"label": s.label, "style": s.style, "color": s.color, **refs})
        out.append({"name": f.name, "xlabel": f.xlabel, "ylabel": f.ylabel, "caption": f.caption,
                    "band": f.band, "kind": f.kind, "xscale": f.xscale, "yscale": f.yscale,
                    "ylim": None if f.ylim is None else [float(v) for v in f.ylim],
                    "x2": None if f.x2 is None else [f.x2[0], float(f.x2[1])],
                    "vlines": [[float(x), str(lab)] for x, lab in f.vlines],
                    "series": series})
    return out


def _figures_in(doc: list[dict], arrays) -> list:
    from heli_id.report.figures import Figure, Series

    figs = []
    for f in doc:
        series = [Series(arrays[s["x"]], arrays[s["y"]], s["label"], s["style"],
                         None if s["yerr"] is None else arrays[s["yerr"]], s.get("color"))
                  for s in f["series"]]
        ylim = f.get("ylim")
        figs.append(Figure(f["name"], f["xlabel"], f["ylabel"], series, f["caption"], f["band"],
                           f["kind"], f["xscale"], f["yscale"],
                           None if ylim is None else tuple(ylim),
                           None if f.get("x2") is None else (f["x2"][0], float(f["x2"][1])),
                           [(float(x), lab) for x, lab in f.get("vlines") or []]))
    return figs


def _params_out(params: dict[str, Parameter]) -> dict:
    return {k: {"value": p.value, "stderr": p.stderr, "unit": p.unit, "experiment": p.experiment}
            for k, p in params.items()}


def _params_in(doc: dict, where: str, kind: str | None) -> dict[str, Parameter]:
    """The stored parameters, checked as every parameter file read is (a hash proves only that
    whoever wrote the entry computed it: a reused entry is data from a shared folder)."""
    from heli_id.io.params import check_parameter

    out = {}
    for k, v in doc.items():
        if not isinstance(v.get("value"), (int, float)) or isinstance(v.get("value"), bool):
            raise CacheMiss(f"parameter {k}: value {v.get('value')!r} is not a number")
        p = Parameter(float(v["value"]), str(v["unit"]),
                      None if v["stderr"] is None else float(v["stderr"]), str(v["experiment"]))
        try:
            check_parameter(where, k, p, kind)
        except InputError as e:
            raise CacheMiss(str(e).removeprefix(where + ": ")) from None
        out[k] = p
    return out


def _unplain(obj: Any) -> Any:
    """The non-finite floats :func:`_plain` wrote as strings, floats again."""
    if isinstance(obj, dict):
        return {k: _unplain(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unplain(v) for v in obj]
    return float(obj) if obj in ("nan", "inf", "-inf") else obj


def _matrices_in(doc: dict) -> dict:
    from heli_id.io.params import check_matrices

    try:
        return check_matrices("entry", _unplain(doc))
    except InputError as e:
        raise CacheMiss(str(e).removeprefix("entry: ")) from None


def entry_digest(key: str, doc: dict, blob: bytes) -> str:
    """The SHA-256 of a whole entry: its key, its JSON (without this digest, canonical form)
    and its arrays' bytes."""
    body = {k: v for k, v in doc.items() if k != "entry_sha256"}
    h = hashlib.sha256(key.encode())
    h.update(json.dumps(body, sort_keys=True, allow_nan=False, separators=(",", ":")).encode())
    h.update(hashlib.sha256(blob).digest())
    return h.hexdigest()


def save(folder: str, key: str, outcome) -> None:
    """Store a run's outcome (its figures already computed)."""
    from heli_id import __version__

    r = outcome.result
    arrays: dict[str, np.ndarray] = {}
    figures = _figures_out(r.figures, arrays)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    blob = buf.getvalue()
    doc = {"format": FORMAT, "schema": SCHEMA, "version": __version__, "key": key,
           "experiment": outcome.experiment, "rig_id": outcome.params.rig_id,
           "rig_kind": outcome.params.rig_kind, "arrays_sha256": hashlib.sha256(blob).hexdigest(),
           "result": {"parameters": _params_out(r.parameters), "diagnostics": r.diagnostics,
                      "matrices": r.matrices, "warnings": r.warnings, "notes": r.notes,
                      "options": r.options, "upstream_used": _params_out(r.upstream_used),
                      "tables": [{"title": t.title, "columns": t.columns, "rows": t.rows}
                                 for t in r.tables], "figures": figures},
           "provenance": outcome.provenance}
    doc = _plain(doc)
    doc["entry_sha256"] = entry_digest(key, doc, blob)
    folder = inside(os.path.dirname(os.path.abspath(folder)), os.path.basename(folder))
    write_bytes(os.path.join(folder, "arrays.npz"), blob)
    write_text(os.path.join(folder, "entry.json"), json.dumps(doc, allow_nan=False))


def load(folder: str, key: str | None):
    """The stored outcome of an unchanged run (``key`` None: of the run as it last succeeded,
    whatever changed since: the stale result a failed rerun keeps); raises :class:`CacheMiss`
    saying why not."""
    from heli_id import __version__
    from heli_id.report.figures import Table

    path = os.path.join(folder, "entry.json")
    if not os.path.lexists(path):
        raise CacheMiss("no cache entry")
    try:
        if os.path.islink(folder) or os.path.islink(path):
            raise CacheMiss("it is a symbolic link (never followed)")
        doc = json.loads(read_nofollow(path, MAX_ENTRY_BYTES).decode("utf-8"))
        if not isinstance(doc, dict):
            raise CacheMiss("not a heli-id cache entry")
        if doc.get("format") != FORMAT or doc.get("schema") != SCHEMA:
            raise CacheMiss("not a heli-id cache entry of this schema")
        if doc.get("version") != __version__:
            raise CacheMiss(f"written by heli-id {doc.get('version')}, this is {__version__}")
        if key is None:
            key = str(doc.get("key"))
        if doc.get("key") != key:
            raise CacheMiss("inputs, options or upstream values changed")
        blob = read_nofollow(os.path.join(folder, "arrays.npz"), MAX_ARRAYS_BYTES)
        if hashlib.sha256(blob).hexdigest() != doc["arrays_sha256"]:
            raise CacheMiss("its arrays do not match their recorded SHA-256")
        if doc.get("entry_sha256") != entry_digest(key, doc, blob):
            raise CacheMiss("edited: it does not match its recorded SHA-256")
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        r, kind = doc["result"], doc["rig_kind"]
        result = ExperimentResult(
            experiment=doc["experiment"], parameters=_params_in(r["parameters"], "entry", kind),
            diagnostics=dict(r["diagnostics"]),
            matrices=_matrices_in(r["matrices"]), warnings=list(r["warnings"]), notes=list(r["notes"]),
            figures=_figures_in(r["figures"], arrays),
            tables=[Table(t["title"], list(t["columns"]), [list(x) for x in t["rows"]])
                    for t in r["tables"]], options=dict(r["options"]),
            upstream_used=_params_in(r["upstream_used"], "entry", kind))
        prov = _unplain(dict(doc["provenance"]))     # its inf, nan TOML floats as a fresh run's
        params = ParameterSet(dict(result.parameters), dict(result.matrices), doc["rig_id"],
                              doc["rig_kind"], [prov])
        return Outcome(doc["experiment"], result, params, [], dict(prov))
    except CacheMiss:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError,
            UnicodeDecodeError, zipfile.BadZipFile) as e:
        raise CacheMiss(f"unreadable ({type(e).__name__}: {e})") from None
