"""Parameter files (TOML) as fixed by ``interface.md``.

A :class:`ParameterSet` holds the identified parameters (value, standard error, unit, the
experiment that gave it), matrices, the rig, and one provenance entry per contributing
experiment (inputs with SHA-256, options, diagnostics). Reading uses :mod:`tomllib`, writing
the maintained ``tomli_w``; files are written atomically.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import tomllib
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from heli_id.errors import InputError
from heli_id.io.atomic import write_text
from heli_id.io.schema import COVARIANCES, LEVELS

SCHEMA = 1


@dataclass(frozen=True)
class Parameter:
    """One identified parameter. ``stderr`` is one standard error (None where none exists)."""

    value: float
    unit: str
    stderr: float | None = None
    experiment: str = ""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"value": float(self.value)}
        if self.stderr is not None and not math.isnan(self.stderr):
            d["stderr"] = float(self.stderr)       # inf kept: not identifiable, not exact
        d["unit"] = self.unit
        if self.experiment:
            d["experiment"] = self.experiment
        return d


@dataclass
class ParameterSet:
    """Parameters, matrices, rig and provenance of one rig (or one experiment's output)."""

    parameters: dict[str, Parameter] = field(default_factory=dict)
    matrices: dict[str, dict[str, Any]] = field(default_factory=dict)
    rig_id: str | None = None
    rig_kind: str | None = None
    provenance: list[dict[str, Any]] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)  # parameter -> file it came from
    # the model kind this is the file of (the -o of a model fit: tf, arx, ss, hw, greybox),
    # written as [heli_id] model_kind; None for a rig's file. A merge (update) is no one
    # fit's file: it carries none
    model_kind: str | None = None

    def __contains__(self, name: str) -> bool:
        return name in self.parameters

    def get(self, name: str, *, needed_by: str = "") -> Parameter:
        if name not in self.parameters:
            who = f"{needed_by} needs" if needed_by else "needs"
            raise InputError(f"{who} parameter '{name}': give a parameter file holding it "
                             "with --params")
        return self.parameters[name]

    def value(self, name: str, *, needed_by: str = "") -> float:
        return self.get(name, needed_by=needed_by).value

    def stderrs(self, keys: Iterable[str]) -> dict[str, float]:
        """Standard errors of those of ``keys`` present with one (for propagation)."""
        return {k: float(self.parameters[k].stderr) for k in keys
                if k in self.parameters and self.parameters[k].stderr}

    def update(self, other: "ParameterSet") -> "ParameterSet":
        """A new set: this one overlaid by ``other`` (later values win)."""
        if other.rig_id and self.rig_id and other.rig_id != self.rig_id:
            raise InputError(f"parameter files are of different rigs: '{self.rig_id}' and "
                             f"'{other.rig_id}'")
        if other.rig_kind and self.rig_kind and other.rig_kind != self.rig_kind:
            raise InputError(f"parameter files are of different rig kinds: '{self.rig_kind}' "
                             f"and '{other.rig_kind}'")
        prov = list(self.provenance)
        for p in other.provenance:
            if p not in prov:
                prov.append(p)
        return ParameterSet(
            parameters={**self.parameters, **other.parameters},
            matrices={**self.matrices, **other.matrices},
            rig_id=other.rig_id or self.rig_id,
            rig_kind=other.rig_kind or self.rig_kind,
            provenance=prov,
            sources={**self.sources, **other.sources},
        )

    # ------------------------------------------------------------ TOML
    def to_dict(self, version: str | None = None) -> dict[str, Any]:
        from heli_id import __version__

        doc: dict[str, Any] = {
            "heli_id": {
                "schema": SCHEMA,
                "version": version or __version__,
                "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                **({"model_kind": self.model_kind} if self.model_kind else {}),
            },
            "rig": {"id": self.rig_id or "unknown", "kind": self.rig_kind or "unknown"},
            "parameters": {k: p.to_dict() for k, p in self.parameters.items()},
        }
        if self.matrices:
            doc["matrices"] = {k: clean(v) for k, v in self.matrices.items()}
        if self.provenance:
            doc["provenance"] = [clean(p) for p in self.provenance]
        return doc

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def write(self, path: str | os.PathLike) -> None:
        write_text(path, ParameterSet(self.parameters, self.matrices, self.rig_id, self.rig_kind,
                                      relocated(self.provenance, path), self.sources,
                                      self.model_kind).to_toml())


def relocated(provenance: list[dict[str, Any]], path: str | os.PathLike) -> list[dict[str, Any]]:
    """The provenance with every model file a fit recorded (``diagnostics.model.path``, an
    absolute path) made relative to the parameter file at ``path``: the two move together."""
    out = []
    for p in provenance:
        model = (p.get("diagnostics") or {}).get("model")
        if isinstance(model, Mapping) and os.path.isabs(str(model.get("path", ""))):
            rel = os.path.relpath(model["path"], os.path.dirname(os.path.abspath(path)))
            p = {**p, "diagnostics": {**p["diagnostics"], "model": {**model, "path": rel}}}
        out.append(p)
    return out


def clean(obj: Any) -> Any:
    """Make a structure TOML/JSON-ready: numpy scalars and arrays to Python, None dropped."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if isinstance(obj, Mapping):
        return {str(k): clean(v) for k, v in obj.items() if v is not None}
    if np is not None and isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj if v is not None]
    if np is not None and isinstance(obj, np.generic):
        return obj.item()
    return obj


def _parameter(path: str, name: str, d: Any, kind: str | None = None) -> Parameter:
    if not isinstance(d, Mapping) or "value" not in d:
        raise InputError(f"{path}: [parameters.{name}] has no 'value'")
    v = d["value"]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{path}: [parameters.{name}] value {v!r} is not a number")
    se = d.get("stderr")
    if se is not None and (isinstance(se, bool) or not isinstance(se, (int, float))):
        raise InputError(f"{path}: [parameters.{name}] stderr {se!r} is not a number")
    unit = d.get("unit")
    if not isinstance(unit, str):
        raise InputError(f"{path}: [parameters.{name}] has no unit")
    p = Parameter(float(v), unit, None if se is None else float(se),
                  str(d.get("experiment", "")))
    check_parameter(path, name, p, kind)
    return p


def _unit_form(unit: str) -> str:
    """A unit written a few equivalent ways, in one form (``N·m``, ``N m``, ``Nm``: ``N*m``)."""
    u = unit.replace("·", "*").replace("²", "^2").replace(" ", "*").strip("*")
    return {"Nm": "N*m", "-": "1", "": "1"}.get(u, u)


def rules(kind: str | None) -> tuple[dict[str, str], tuple[str, ...]]:
    """A rig kind's model parameters: their units, and those positive by their physics
    (declared once, in :mod:`heli_id.io.schema`, which the rig models take them from).
    Another kind's file (a generic model's) names its own parameters: none."""
    from heli_id.io.schema import RULES

    return RULES.get(kind or "", ({}, ()))


def check_parameter(path: str, name: str, p: Parameter, kind: str | None = None) -> None:
    """The one check of every parameter read, for every command: a finite value, a standard
    error that is absent, zero or positive, or infinite (not identifiable: carried as such),
    the unit of the rig model's parameter of that name, the sign its physics fixes, and for
    an order (:data:`heli_id.io.schema.LEVELS`) one of its whole numbers."""
    where = f"{path}: [parameters.{name}]"
    if not math.isfinite(p.value) or abs(p.value) > MAX_MAGNITUDE:
        raise InputError(f"{where} value {p.value!r} is not a finite number of magnitude at "
                         f"most {MAX_MAGNITUDE:g}")
    if p.stderr is not None and (math.isnan(p.stderr) or p.stderr < 0):
        raise InputError(f"{where} stderr {p.stderr!r}: a standard error is zero or positive "
                         "(inf: not identifiable)")
    units, positive = rules(kind)
    if name in units and _unit_form(p.unit) != _unit_form(units[name]):
        raise InputError(f"{where} unit '{p.unit}': {name} is in {units[name]}")
    if name in positive and not p.value > 0:
        raise InputError(f"{where} value {p.value!r}: {name} is positive")
    levels = LEVELS.get(kind or "", {}).get(name)
    if levels and p.value not in levels:
        raise InputError(f"{where} value {p.value!r}: {name} is a whole number, one of "
                         f"{', '.join(map(str, levels))}")


MAX_TOML_BYTES = 32 * 2**20       # a parameter file, manifest or controller file
MAX_DEPTH = 24                    # tables and arrays nested (the deepest written: about 8)
MAX_MATRIX_ENTRIES = 100_000      # one matrix's entries (an order-300 state space)
MAX_MAGNITUDE = 1e150             # past this a number overflows the simulations it enters


def load_toml(path: str, what: str, limit: int = MAX_TOML_BYTES) -> dict[str, Any]:
    """A TOML document, or one line naming the file and what is wrong with it: the one
    guarded read of every TOML file (a regular file of at most ``limit`` bytes, never a FIFO;
    tables and arrays nested at most :data:`MAX_DEPTH` deep, checked without recursion)."""
    from heli_id.io.atomic import read_regular

    try:
        # a leading byte-order mark (an editor's UTF-8 with BOM) is not TOML: dropped, as the
        # CSV reader drops it
        text = read_regular(path, limit).decode("utf-8").removeprefix("\ufeff")
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what}") from None
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: cannot read {what} (not UTF-8 text: byte {e.start})") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} ({e.strerror or e})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not a valid TOML {what} ({e})") from None
    except RecursionError:
        raise InputError(f"{path}: not a {what}: tables or arrays nested deeper than "
                         f"{MAX_DEPTH} levels") from None
    _check_depth(path, doc, what)
    return doc


def _check_depth(path: str, doc: Any, what: str) -> None:
    stack = [(doc, 1, "")]
    while stack:
        node, depth, key = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(f"{path}: not a {what}: '{key}' nests tables or arrays deeper than "
                             f"{MAX_DEPTH} levels")
        items = node.items() if isinstance(node, dict) else \
            enumerate(node) if isinstance(node, list) else ()
        stack.extend((v, depth + 1, f"{key}.{k}" if key else str(k)) for k, v in items
                     if isinstance(v, (dict, list)))


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_array(where: str, value: Any, *, finite: bool = True,
                limit: int = MAX_MATRIX_ENTRIES) -> tuple[int, ...]:
    """A number, a list of numbers or a rectangular list of such lists (no deeper), of at most
    ``limit`` entries, each finite and at most :data:`MAX_MAGNITUDE` (``finite``; else any
    number, NaN and inf included); its shape, or one line naming ``where``."""
    if _number(value):
        rows = [[value]]
        shape: tuple[int, ...] = ()
    elif isinstance(value, list) and all(_number(v) for v in value):
        rows, shape = [value], (len(value),)
    elif isinstance(value, list) and all(isinstance(r, list) for r in value):
        n = len(value[0])
        bad = next((i for i, r in enumerate(value) if len(r) != n), None)
        if bad is not None:
            raise InputError(f"{where}: row {bad + 1} has {len(value[bad])} entries, row 1 has "
                             f"{n}: a matrix is rectangular")
        rows, shape = value, (len(value), n)
    else:
        raise InputError(f"{where}: not a number, a list of numbers or a list of rows of numbers")
    size = 1 if not shape else shape[0] * (shape[1] if len(shape) > 1 else 1)
    if size > limit:
        raise InputError(f"{where}: {size} entries, more than the {limit} a matrix may hold")
    for i, r in enumerate(rows):
        for j, x in enumerate(r):
            if not _number(x):
                raise InputError(f"{where}: entry ({i + 1}, {j + 1}) {x!r} is not a number")
            if finite and not (math.isfinite(x) and abs(x) <= MAX_MAGNITUDE):
                raise InputError(f"{where}: entry ({i + 1}, {j + 1}) {x!r} is not a finite "
                                 "number")
    return shape


def check_matrices(path: str, doc: Any) -> dict[str, dict[str, Any]]:
    """``[matrices.NAME]`` tables: a finite rectangular ``value`` with a ``unit`` (and a
    ``stderr`` of numbers of the same shape, where given)."""
    if not isinstance(doc, Mapping):
        raise InputError(f"{path}: [matrices] must be a table of [matrices.NAME] tables")
    out = {}
    for name, m in doc.items():
        where = f"{path}: [matrices.{name}]"
        if not isinstance(m, Mapping) or "value" not in m:
            raise InputError(f"{where} has no 'value'")
        if not isinstance(m.get("unit"), str):
            raise InputError(f"{where} has no unit")
        shape = check_array(f"{where} value", m["value"])
        if "stderr" in m and check_array(f"{where} stderr", m["stderr"], finite=False) != shape:
            raise InputError(f"{where}: stderr is not of the shape of value {list(shape)}")
        if name in COVARIANCES:
            check_covariance(where, m["value"], shape)
        out[str(name)] = dict(m)
    return out


def check_covariance(where: str, value: Any, shape: tuple[int, ...]) -> None:
    """A covariance matrix (:data:`heli_id.io.schema.COVARIANCES`): square, symmetric (to
    1e-9 of its largest entry) and positive semi-definite (no eigenvalue below -1e-9 of the
    largest); one line naming ``where`` otherwise."""
    import numpy as np

    if len(shape) != 2 or shape[0] != shape[1]:
        raise InputError(f"{where}: a covariance is a square matrix, this one is "
                         f"{' × '.join(map(str, shape)) or 'a number'}")
    M = np.asarray(value, float)
    scale = float(np.max(np.abs(M))) or 1.0
    i, j = np.unravel_index(np.argmax(np.abs(M - M.T)), M.shape)
    if abs(M[i, j] - M[j, i]) > 1e-9 * scale:
        raise InputError(f"{where}: not symmetric (entry ({i + 1}, {j + 1}) {M[i, j]:g}, entry "
                         f"({j + 1}, {i + 1}) {M[j, i]:g}): a covariance is symmetric positive "
                         "semi-definite")
    low = float(np.linalg.eigvalsh(M)[0])
    if low < -1e-9 * scale:
        raise InputError(f"{where}: not positive semi-definite (an eigenvalue {low:g}): a "
                         "covariance is symmetric positive semi-definite")


def _table_of_tables(path: str, doc: Mapping, key: str) -> Mapping:
    part = doc.get(key, {})
    if not isinstance(part, Mapping):
        raise InputError(f"{path}: [{key}] must be a table of [{key}.NAME] tables, not "
                         f"{type(part).__name__ if not isinstance(part, list) else 'an array'}")
    return part


#: the keys of a provenance entry the commands read, and the TOML type each must have
PROVENANCE_KEYS = {"experiment": str, "kind": str, "command": str, "options": Mapping,
                   "diagnostics": Mapping, "upstream": Mapping, "init": Mapping,
                   "set": Mapping, "inputs": list, "matrices": list, "warnings": list,
                   "notes": list}
_TYPE_NAMES = {str: "a string", Mapping: "a table", list: "an array"}


def check_provenance(path: str, index: int, entry: Mapping[str, Any]) -> None:
    """One [[provenance]] entry: each key a command reads of the type it is written with
    (a hand edit that makes ``options`` a string is one line, not a traceback where it is
    read); ``matrices`` (the matrices the fit wrote) a list of names."""
    for key, kind in PROVENANCE_KEYS.items():
        if key in entry and not isinstance(entry[key], kind):
            raise InputError(f"{path}: [[provenance]] entry {index + 1}: {key} must be "
                             f"{_TYPE_NAMES[kind]}, not {entry[key]!r:.40}")
    if not all(isinstance(m, str) for m in entry.get("matrices", [])):
        raise InputError(f"{path}: [[provenance]] entry {index + 1}: matrices must list the "
                         "matrices' names")


def read_params(path: str | os.PathLike) -> ParameterSet:
    """Read one parameter file through its schema (the header, the rig, ``[parameters]`` a
    table of finite values with units, ``[matrices]`` finite rectangular arrays with units,
    ``[[provenance]]`` a list of tables); refuse with one line naming the file, the key and
    what is wrong."""
    path = os.fspath(path)
    return params_from_doc(load_toml(path, "parameter file"), path)


def params_from_doc(doc: Mapping[str, Any], path: str) -> ParameterSet:
    """A parameter file's TOML content (as :func:`read_params` reads it), checked the same
    way; ``path`` names it in refusals."""
    head = doc.get("heli_id")
    if not isinstance(head, Mapping) or "schema" not in head:
        raise InputError(f"{path}: not a heli-id parameter file (no [heli_id] schema)")
    if type(head["schema"]) is not int:          # not "1", 1.0 nor true (which equal 1)
        import json

        raise InputError(f"{path}: [heli_id] schema = {json.dumps(head['schema'], default=str)}"
                         f": the schema is the integer {SCHEMA} (schema = {SCHEMA})")
    if head["schema"] != SCHEMA:
        raise InputError(f"{path}: parameter file schema {head['schema']} is not supported "
                         f"(this version reads schema {SCHEMA})")
    rig = doc.get("rig", {}) if isinstance(doc.get("rig", {}), Mapping) else {}
    params = {k: _parameter(path, k, d, rig.get("kind"))
              for k, d in _table_of_tables(path, doc, "parameters").items()}
    mats = check_matrices(path, doc.get("matrices", {}))
    if not params and not mats:
        raise InputError(f"{path}: holds no parameters and no matrices: nothing to use")
    prov = doc.get("provenance", [])
    if not isinstance(prov, list) or not all(isinstance(p, Mapping) for p in prov):
        raise InputError(f"{path}: [[provenance]] must be a list of tables")
    for i, entry in enumerate(prov):
        check_provenance(path, i, entry)
    rid = rig.get("id")
    kind = rig.get("kind")
    model_kind = head.get("model_kind")
    if model_kind is not None and not isinstance(model_kind, str):
        raise InputError(f"{path}: [heli_id] model_kind {model_kind!r} is not a model kind's "
                         "name")
    return ParameterSet(params, mats, None if rid in (None, "unknown") else rid,
                        None if kind in (None, "unknown") else kind, list(prov),
                        {k: path for k in params}, model_kind)


def merge_params(paths: Iterable[str | os.PathLike]) -> ParameterSet:
    """Read files in order, later values winning (``--params``, ``params merge``)."""
    out = ParameterSet()
    for p in paths:
        out = out.update(read_params(p))
    return out
