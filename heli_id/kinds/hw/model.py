"""The stored Hammerstein–Wiener model: :class:`HWModel`, what ``fit hw -o`` writes and what
``validate``, ``simulate`` and :mod:`heli_id.api` read back.

The parameter file (``interface.md``'s TOML) holds

- ``[parameters.*]`` with value, stderr, unit: each input map's (``{input}_lower``,
  ``{input}_upper``, ``{input}_slope_lower``, ``{input}_v_j``, ``{input}_c_j``), the linear
  block's ``den_1 … den_N`` and ``num_{input}_0 … num_{input}_M`` (descending powers of s in
  continuous time, ascending powers of q⁻¹ in discrete time), ``delay`` [s] when estimated,
  the output map's ``{output}_lower`` …, ``offset`` when estimated;
- ``[matrices.den]``, ``[matrices.num]`` (one row per input), ``[matrices.x0]`` (one row of
  the linear block's initial state per estimation record, zeros with ``--x0 zero``);
- a provenance entry with ``experiment = "hw"`` and ``kind = "hw"`` whose ``diagnostics.hw``
  is the structure: inputs, output, each map's kind and fixed constants (break points,
  scale), the block's time, orders, sample time [s], the fixed delay [s], the x0 rule, the
  signals' units.

:meth:`HWModel.from_params` reads it back and refuses, in one line naming the file and the
key, a file of another kind, a missing or mis-shaped entry, a non-finite number or a unit that
is not the structure's.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.kinds.base import (StoredModel, as_params, as_records, finite_simulation,
                                parameters_unit, records_validation)
from heli_id.io.params import Parameter, ParameterSet
from heli_id.kinds.hw import estimator as E
from heli_id.kinds.hw import maps
from heli_id.kinds.hw.linear import frequency_response

KIND = "hw"


def coefficient_units(yu: str, uu: str, time: str, N: int, M: int):
    """(num units, den units) of the linear block: [y]/[u]·s^−k and 1/s^i in continuous
    time (as ``fit tf``), [y]/[u] and 1 in discrete time."""
    from heli_id.kinds.bode import gain_unit
    from heli_id.kinds.tf.experiment import coefficient_units as tf_units

    if time == "continuous":
        return tf_units(yu, uu, N, M)
    return [gain_unit(yu, uu)] * (M + 1), ["1"] * N


@dataclass(frozen=True, kw_only=True)
class HWModel:
    """A Hammerstein–Wiener model (:mod:`heli_id.kinds.hw.estimator`'s structure) with its
    values; ``parameters`` keep the standard errors and units the file holds."""

    structure: E.Structure
    theta: np.ndarray                 # without the initial states
    delay: float                      # the fixed delay [s] (0 when estimated: in theta)
    x0: np.ndarray                    # records × N, the estimation records' initial states
    units: dict[str, str]
    parameters: dict[str, Parameter] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------ the linear block
    def _slices(self):
        return replace_x0(self.structure, "zero").slices(1)

    @property
    def den(self) -> np.ndarray:
        return np.r_[1.0, self.theta[self._slices()["den"]]]

    @property
    def num(self) -> list[np.ndarray]:
        sl = self._slices()
        return [self.theta[sl[("num", i)]] for i in range(len(self.structure.inputs))]

    @property
    def tau(self) -> float:
        sl = self._slices()
        return float(self.theta[sl["delay"]][0]) if self.structure.delay_free else self.delay

    @property
    def poles(self) -> np.ndarray:
        """The linear block's poles (s-plane in continuous time, z-plane in discrete)."""
        return np.roots(self.den)

    @property
    def zeros(self) -> list[np.ndarray]:
        """The linear block's zeros, per input."""
        out = []
        for b in self.num:              # b_0 s^M + … (or b_0 + b_1 z⁻¹ + …: the same roots in z)
            bb = np.trim_zeros(np.asarray(b, float), "f")
            out.append(np.roots(bb) if bb.size > 1 else np.zeros(0, complex))
        return out

    def freqresp(self, w) -> np.ndarray:
        """The linear block's frequency response at ω [rad/s], one row per input."""
        s = self.structure
        return np.array([frequency_response(s.time, self.den, b, self.tau, s.T, w)
                         for b in self.num])

    # ------------------------------------------------------------ simulation
    def _theta(self, s: E.Structure, x0row) -> np.ndarray:
        sl = s.slices(1)
        th = np.zeros(sl["size"])
        th[:self.theta.size] = self.theta
        if s.x0 == "estimate":
            th[sl[("x0", 0)]] = x0row
        return th

    def _data(self, record) -> tuple[np.ndarray, E.Data, float]:
        s = self.structure
        sig = record.signal if hasattr(record, "signal") else (lambda k: np.asarray(record[k],
                                                                                      float))
        label = getattr(record, "label", "record")
        t = np.asarray(sig("t"), float)
        if t.size < 3:
            raise InputError(f"{label}: too few samples for a simulation")
        T = float(np.median(np.diff(t)))
        if s.time == "discrete" and abs(T - s.T) > 1e-6 * s.T:
            raise InputError(f"{label}: sample time {T:g} s differs from the discrete model's "
                             f"{s.T:g} s")
        U = np.column_stack([sig(u) for u in s.inputs])
        y = np.asarray(sig(s.output), float) if _has(record, s.output) else np.zeros(t.size)
        return t, E.Data(U, y, label), T

    def simulate(self, record, x0: str = "zero") -> dict[str, np.ndarray]:
        """The model's output on a record's inputs (a :class:`heli_id.io.record.Record` or a
        mapping of arrays with ``t``): {output: ŷ}. ``x0``: ``zero`` (rest), ``fit`` (the first
        estimation record's fitted state), ``estimate`` (fitted on the record's output)."""
        _, d, T = self._data(record)
        s = E.Structure(**{**self.structure.__dict__, "T": T,
                           "x0": "zero" if x0 == "zero" else "estimate"})
        if x0 == "zero":
            row = np.zeros(0)
        elif x0 == "fit":
            row = self.x0[0] if self.x0.size else np.zeros(s.N)
        elif x0 == "estimate":
            row = self._estimate_state(s, d)
        else:
            raise InputError(f"hw: initial state {x0!r}: choose zero, fit or estimate")
        return {s.output: E.simulate(s, self._theta(s, row), d, 0, 1, self.delay)}

    def _estimate_state(self, s: E.Structure, d: E.Data) -> np.ndarray:
        """The linear block's initial state fitted to the record's output, the model fixed."""
        from heli_id.solvers.lm import levenberg_marquardt

        prob = E.Problem(s, [d], self.delay)
        cols = s.slices(1)[("x0", 0)]
        base = self._theta(s, np.zeros(s.N))

        def full(x):
            th = base.copy()
            th[cols] = x
            return th

        def rj(x):
            r, J = prob.residual_jacobian(full(x))
            return r, J[:, cols]
        res = levenberg_marquardt(rj, lambda x: prob.residual(full(x)), np.zeros(s.N),
                                  np.full(s.N, -np.inf), np.full(s.N, np.inf), max_iter=100)
        return res.x

    def validate(self, records: Sequence, window=None, x0: str | None = None) -> list:
        """The project's validation records (:mod:`heli_id.solvers.validation_records`), one
        per record, each cut to ``window`` = (t_start, t_end) [s] when given; ``x0`` as in
        :meth:`simulate`, default the fit's own rule."""
        return [v for v, _ in self.validation_traces(records, window, x0)]

    def validation_traces(self, records, window=None, x0=None) -> list:
        """(ValidationRecord, (t, y, ŷ)) per record."""
        from heli_id.solvers.validation_records import validation_record

        mode = x0 or self.structure.x0
        out = []
        for rec in records:
            if window is not None and hasattr(rec, "window"):
                rec = rec.window(*window)
            t, d, _ = self._data(rec)
            if not _has(rec, self.structure.output):
                raise InputError(f"{d.label}: no column '{self.structure.output}' to validate "
                                 "the model's output against")
            yh = self.simulate(rec, mode)[self.structure.output]
            o = self.structure.output
            out.append((validation_record(file=d.label, t=t, y={o: d.y}, yhat={o: yh}, x0=mode,
                                          single=True, units={o: self.units.get(o, "1")}),
                        (t, d.y, yh)))
        return out

    # ------------------------------------------------------------ the parameter file
    def structure_doc(self) -> dict[str, Any]:
        s = self.structure

        def m(spec):
            return {"kind": spec.kind, "order": spec.order, "breaks": list(spec.breaks),
                    "scale": spec.scale}
        return {"inputs": list(s.inputs), "output": s.output,
                "input_maps": [m(x) for x in s.in_maps], "output_map": m(s.out_map),
                "time": s.time, "poles": s.N, "zeros": s.M, "sample_time_s": s.T,
                "x0": s.x0, "offset": s.offset, "delay_estimated": s.delay_free,
                "delay_s": self.tau, "units": dict(self.units)}

    def matrices(self) -> dict[str, dict[str, Any]]:
        yu = self.units.get(self.structure.output, "1")
        return {"den": {"value": self.den.tolist(), "unit": parameters_unit("den_")},
                "num": {"value": [b.tolist() for b in self.num],
                        "unit": parameters_unit("num_")},
                "x0": {"value": np.atleast_2d(self.x0).tolist() if self.x0.size else
                       [[0.0] * self.structure.N], "unit": yu}}

    def to_params(self) -> dict[str, Any]:
        """The TOML content of the parameter file (module doc)."""
        prov = {"experiment": KIND, "kind": KIND, "options": dict(self.options),
                "diagnostics": {**self.diagnostics, "hw": self.structure_doc()}}
        return ParameterSet(dict(self.parameters), self.matrices(),
                            provenance=[prov]).to_dict()

    @classmethod
    def from_params(cls, src) -> "HWModel":
        """The model of a parameter file (a path, its TOML content, or a ParameterSet read
        from it); refused in one line naming the file and the key (module doc)."""
        from heli_id.io.params import params_from_doc, read_params

        if isinstance(src, ParameterSet):
            ps, path = src, (sorted(set(src.sources.values())) or ["parameter file"])[0]
        elif isinstance(src, Mapping):
            ps, path = params_from_doc(src, "parameter file"), "parameter file"
        else:
            path = os.fspath(src)
            ps = read_params(path)
        return read_model(ps, path)


def replace_x0(s: E.Structure, x0: str) -> E.Structure:
    return E.Structure(**{**s.__dict__, "x0": x0})


def _has(record, name: str) -> bool:
    return record.has(name) if hasattr(record, "has") else name in record


# ------------------------------------------------------------------ reading
def hw_entry(ps: ParameterSet, path: str) -> dict[str, Any]:
    """The last provenance entry of kind ``hw``; refused when there is none."""
    prov = next((p for p in reversed(ps.provenance) if p.get("kind") == KIND
                 or p.get("experiment") == KIND), None)
    if prov is None:
        raise InputError(f"{path}: not a fit hw parameter file (no [[provenance]] entry of "
                         "kind 'hw')")
    return prov


def _need(d: Mapping, key: str, typ, path: str, where: str):
    v = d.get(key)
    if not isinstance(v, typ) or isinstance(v, bool) and typ is not bool:
        raise InputError(f"{path}: {where}.{key} is {v!r}: not what the hw structure holds "
                         "there")
    return v


def _opt(d: Mapping, key: str, typ, default, path: str, where: str):
    """``d[key]`` checked as :func:`_need` does, or ``default`` where the file has none."""
    return default if d.get(key) is None else _need(d, key, typ, path, where)


#: the largest linear block and map order a file may record (as ``fit tf --poles``)
MAX_ORDER = 20


def _map_spec(d: Any, path: str, where: str) -> maps.MapSpec:
    if not isinstance(d, Mapping):
        raise InputError(f"{path}: {where} is not a table of the map's kind and constants")
    kind = _need(d, "kind", str, path, where)
    if kind not in maps.KINDS:
        raise InputError(f"{path}: {where}.kind '{kind}': not a map (choose "
                         f"{', '.join(maps.KINDS)})")
    order = _opt(d, "order", int, 0, path, where)
    if not 0 <= order <= MAX_ORDER:
        raise InputError(f"{path}: {where}.order {order}: a map's order is 0 … {MAX_ORDER}")
    breaks = _opt(d, "breaks", list, [], path, where)
    if not all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in breaks):
        raise InputError(f"{path}: {where}.breaks {breaks!r}: numbers expected")
    breaks = tuple(float(b) for b in breaks)
    scale = float(_opt(d, "scale", (int, float), 1.0, path, where))
    if kind == "pwlinear" and (len(breaks) != order or order < 2 or np.any(np.diff(breaks) <= 0)):
        raise InputError(f"{path}: {where}.breaks: {order} increasing break points expected")
    if not (math.isfinite(scale) and scale != 0) or not all(map(math.isfinite, breaks)):
        raise InputError(f"{path}: {where}: its constants are not finite")
    return maps.MapSpec(kind, order, breaks, scale)


def read_structure(doc: Mapping, path: str) -> tuple[E.Structure, float, dict[str, str]]:
    where = "[[provenance]] diagnostics.hw"
    if not isinstance(doc, Mapping):
        raise InputError(f"{path}: {where} is missing: the file does not record its structure")
    inputs = _need(doc, "inputs", list, path, where)
    ims = _need(doc, "input_maps", list, path, where)
    if not inputs or len(ims) != len(inputs):
        raise InputError(f"{path}: {where}.input_maps: one map per input expected "
                         f"({len(inputs)} inputs, {len(ims)} maps)")
    time = _need(doc, "time", str, path, where)
    if time not in ("continuous", "discrete"):
        raise InputError(f"{path}: {where}.time '{time}': continuous or discrete")
    N, M = _need(doc, "poles", int, path, where), _need(doc, "zeros", int, path, where)
    T = float(_need(doc, "sample_time_s", (int, float), path, where))
    if not 1 <= N <= MAX_ORDER or not 0 <= M < N + (time == "discrete") or not (
            math.isfinite(T) and T > 0):
        raise InputError(f"{path}: {where}: poles {N}, zeros {M}, sample time {T} s are not "
                         "a valid linear block")
    delay = float(_opt(doc, "delay_s", (int, float), 0.0, path, where))
    if not (math.isfinite(delay) and delay >= 0):
        raise InputError(f"{path}: {where}.delay_s {delay!r}: a delay is finite and ≥ 0")
    s = E.Structure(tuple(str(u) for u in inputs), str(_need(doc, "output", str, path, where)),
                    tuple(_map_spec(m, path, f"{where}.input_maps[{k}]") for k, m in
                          enumerate(ims)),
                    _map_spec(doc.get("output_map"), path, f"{where}.output_map"), time, N, M,
                    T, x0=_opt(doc, "x0", str, "zero", path, where),
                    offset=_opt(doc, "offset", bool, False, path, where),
                    delay_free=_opt(doc, "delay_estimated", bool, False, path, where))
    if s.x0 not in ("zero", "estimate"):
        raise InputError(f"{path}: {where}.x0 '{s.x0}': zero or estimate")
    units = {str(k): str(v) for k, v in _opt(doc, "units", dict, {}, path, where).items()}
    return s, delay, units


def parameter_units(s: E.Structure, units: Mapping[str, str]) -> dict[str, str]:
    """Each parameter's unit by the structure (the file's must agree)."""
    yu = units.get(s.output, "1")
    out = {}
    for u, m in zip(s.inputs, s.in_maps):
        out.update({f"{u}_{n}": un for n, un in zip(m.names, m.units(units.get(u, "1")))})
        nu, du = coefficient_units(yu, units.get(u, "1"), s.time, s.N, s.M)
        out.update({f"num_{u}_{i}": nu[i] for i in range(s.M + 1)})
    out.update({f"den_{j}": du[j - 1] for j in range(1, s.N + 1)})
    if s.delay_free:
        out["delay"] = "s"
    out.update({f"{s.output}_{n}": un for n, un in zip(s.out_map.names, s.out_map.units(yu))})
    if s.offset:
        out["offset"] = yu
    return out


def read_model(ps: ParameterSet, path: str) -> HWModel:
    prov = hw_entry(ps, path)
    s, delay, units = read_structure((prov.get("diagnostics") or {}).get("hw"), path)
    want = parameter_units(s, units)
    names = [n for n in s.names(1) if not n.startswith("x0_")]
    theta = np.empty(len(names))
    for k, n in enumerate(names):
        if n not in ps.parameters:
            raise InputError(f"{path}: [parameters.{n}] is missing (the hw structure has it)")
        p = ps.parameters[n]
        if p.unit.replace(" ", "") != want[n].replace(" ", ""):
            raise InputError(f"{path}: [parameters.{n}] unit '{p.unit}': the structure says "
                             f"'{want[n]}'")
        theta[k] = p.value
    _repeated(ps, path, dict(zip(names, theta)), s)
    x0 = np.asarray((ps.matrices.get("x0") or {}).get("value", [[0.0] * s.N]), dtype=object)
    try:
        x0 = np.atleast_2d(np.asarray(x0.tolist(), float))
    except (TypeError, ValueError):
        raise InputError(f"{path}: [matrices.x0] is not a table of numbers") from None
    if x0.shape[1] != s.N or not np.all(np.isfinite(x0)):
        raise InputError(f"{path}: [matrices.x0] has shape {x0.shape}: one row of {s.N} finite "
                         "numbers per estimation record expected")
    return HWModel(structure=s, theta=theta, delay=0.0 if s.delay_free else delay, x0=x0,
                   units=units, parameters={n: ps.parameters[n] for n in names},
                   diagnostics={k: v for k, v in (prov.get("diagnostics") or {}).items()
                                if k != "hw"}, options=dict(prov.get("options") or {}))


def _repeated(ps: ParameterSet, path: str, values: dict[str, float], s: E.Structure) -> None:
    """[matrices.den] (1, den_1 … den_N) and [matrices.num] (a row num_u_0 … num_u_M per
    input) agree with the parameters (:func:`heli_id.kinds.base.check_repeated`)."""
    from heli_id.kinds.base import check_repeated

    rows = {"den": [[f"den_{j}" for j in range(1, s.N + 1)]],
            "num": [[f"num_{u}_{i}" for i in range(s.M + 1)] for u in s.inputs]}
    pairs = []
    for key, names in rows.items():
        if key not in ps.matrices:
            continue
        try:
            v = np.atleast_2d(np.asarray(ps.matrices[key]["value"], float))
        except (TypeError, ValueError):
            v = np.zeros((0, 0))
        lead = int(key == "den")            # den's leading 1
        if v.shape != (len(names), len(names[0]) + lead):
            raise InputError(f"{path}: [matrices.{key}] has shape {list(v.shape)}: the hw "
                             f"structure's is {[len(names), len(names[0]) + lead]}")
        pairs += [(n, values[n], key, (r, i + lead) if key == "num" else i + lead, v[r, i + lead])
                  for r, row in enumerate(names) for i, n in enumerate(row)]
    check_repeated(path, pairs)


# ------------------------------------------------------------------ the kind's stored model
@dataclass(frozen=True, kw_only=True)
class HWFile(StoredModel):
    """A ``fit hw`` parameter file as the kind's stored model (:mod:`heli_id.kinds.base`):
    :class:`HWModel` read through its schema, with the protocol every kind offers."""

    kind = "hw"
    what = "a Hammerstein–Wiener model"
    x0_modes = ("zero", "fit", "estimate")

    hw: HWModel

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "HWFile":
        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: a fit hw parameter file holds its model: --model is "
                             "for grey-box model files")
        hw = read_model(params, path)
        s = hw.structure
        return cls(path=path, params=params, inputs=tuple(s.inputs), outputs=(s.output,),
                   x0=s.x0, hw=hw)

    def units(self) -> dict[str, str]:
        return dict(self.hw.units)

    @property
    def poles(self) -> np.ndarray:
        return self.hw.poles

    @property
    def continuous(self) -> bool:
        return self.hw.structure.time == "continuous"

    @property
    def zeros(self) -> np.ndarray:
        return self.hw.zeros

    def freqresp(self, w):
        return self.hw.freqresp(w)

    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        t = record.uniform_time(2, "a simulation", any_rate=True) if hasattr(
            record, "uniform_time") else np.asarray(record["t"], float)
        with np.errstate(over="ignore", invalid="ignore"):      # an overflow is refused below
            out = self.hw.simulate(record, self.x0_mode(x0) if x0 else "zero")
        finite_simulation(self.path, getattr(record, "label", "the record"), t, out)
        return {"t": t, **out}

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = ""):
        from heli_id.kinds.validating import record_figure

        records = as_records(records)
        mode = self.x0_mode(x0)
        win = None if window == (None, None) else tuple(window)
        with np.errstate(over="ignore", invalid="ignore"):      # an overflow is refused below
            pairs = self.hw.validation_traces(records, win, mode)
        o = self.hw.structure.output
        for r, (t, _, yh) in pairs:
            finite_simulation(self.path, r.file, t, {o: yh})
        figs = [record_figure(f"hw_{o}", r, t, y, yh, o, self.hw.units.get(o, "1"))
                for r, (t, y, yh) in pairs]
        return records_validation(self, records, [r for r, _ in pairs], figs, command)


MODEL = HWFile
