"""A user's grey-box model, from a model file (the grey-box experiment, ``simulate`` and
``validate``; ``models-and-linear.md``).

A model file is a Python module, the user's own code, run with the user's rights like a MATLAB
idnlgrey file: ``STATES``, ``INPUTS`` and ``OUTPUTS`` (lists of names; inputs and outputs are
columns of the data), ``PARAMETERS`` (name → start value, or a table ``{value, lower, upper,
fixed, unit}``), ``ode(x, u, p)`` returning ẋ (x, u CasADi column vectors, p a dict of CasADi
scalars by name), and optionally ``output(x, u, p)`` (by default the states named in
``OUTPUTS``). It runs only from the path given on the command line or in a manifest (resolved
relative to the manifest), or from the name of a model bundled with heli-id (``ce150``,
``quanser``, ``quanser-laas``); it is never searched for on ``sys.path`` nor in an output
folder, and it is loaded under a private module name, so that it shadows nothing.

Everything is checked once, here, with one line naming the file: an import error (with its
line), missing or malformed declarations, a start outside its bounds, ``ode`` or ``output``
returning the wrong number of values.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import traceback
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from heli_id.errors import InputError

BUNDLED = {"ce150": "ce150.py", "quanser": "quanser.py", "quanser-laas": "quanser_laas.py"}


@dataclass(frozen=True)
class ParamDecl:
    value: float
    lower: float = -math.inf
    upper: float = math.inf
    fixed: bool = False
    unit: str = "1"


@dataclass
class ModelFile:
    path: str
    name: str
    sha256: str
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    parameters: dict[str, ParamDecl]
    f: Any = field(repr=False)            # casadi Function (x, u, p) -> xdot
    h: Any = field(repr=False)            # casadi Function (x, u, p) -> y
    rig_kind: str | None = None
    state_units: list[str] = field(default_factory=list)
    state_bounds: list[tuple[float, float]] = field(default_factory=list)   # per state

    def __post_init__(self):
        if not self.state_bounds:
            self.state_bounds = [(-math.inf, math.inf)] * len(self.states)

    @property
    def param_names(self) -> list[str]:
        return list(self.parameters)

    def output_states(self) -> list[int | None]:
        """For each output, the index of the state it is (the default output), else None."""
        return [self.states.index(o) if o in self.states else None for o in self.outputs]

    def readings(self, p=None) -> dict[int, tuple[int, float, float]]:
        """State → (output, a, b) for each output named as a state, y = a·x + b at the
        parameter values ``p`` (the start values when None): an output function may offset
        it (the Quanser's encoder elevation), and a state taken from data must undo that."""
        import casadi as ca

        from heli_id.models.structure import measured_states

        pv = np.array([d.value for d in self.parameters.values()] if p is None else p, float)
        nx, nu = len(self.states), len(self.inputs)
        meas = measured_states(self.h, nx, nu, pv)
        y0 = np.array(self.h(np.zeros(nx), ca.DM(np.zeros(nu)), ca.DM(pv))).ravel()
        out = {}
        for j, i in enumerate(self.output_states()):
            if i is not None:
                k, a = meas.get(i, (j, 1.0))
                out[i] = (j, a, float(y0[j])) if k == j else (j, 1.0, 0.0)
        return out

    def states_from(self, y, x, readings) -> np.ndarray:
        """``x`` with the states ``readings`` names set from one sample of the outputs ``y``."""
        x = np.array(x, float)
        for i, (j, a, b) in readings.items():
            x[i] = (y[j] - b) / a
        return x


def bundled_path(name: str) -> str:
    from importlib.resources import files

    return str(files("heli_id.models.library") / BUNDLED[name])


def is_path(spec: str) -> bool:
    """A model given as a file: its name holds a '/' (or '\\') or ends in '.py'. Anything
    else is the name of a bundled model, whatever the current folder holds."""
    return "/" in spec or "\\" in spec or os.sep in spec or spec.endswith(".py")


def resolve(spec: str, base: str | None = None) -> str:
    """The file a model stands for: a bare name is always a bundled model (a file or folder
    of that name in the current folder shadows nothing); a path (:func:`is_path`) is a file,
    relative to ``base`` (a manifest's folder) when given. Nothing is searched."""
    if not is_path(spec):
        if spec in BUNDLED:
            return bundled_path(spec)
        raise InputError(f"{spec}: no bundled model of that name (bundled: "
                         f"{', '.join(BUNDLED)}); give a model file as a path (./{spec}.py)")
    path = os.path.join(base, spec) if base and not os.path.isabs(spec) else spec
    if not os.path.isfile(path):
        raise InputError(f"{spec}: no such model file")
    return os.path.normpath(path)


def _import(path: str, source: bytes):
    name = "heli_id_model_" + hashlib.sha256(source).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise InputError(f"{path}: cannot be loaded as a Python model file")
    module = importlib.util.module_from_spec(spec)
    if b"\0" in source:
        raise InputError(f"{path}: the model file is not Python text (a binary file?)")
    try:
        source.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: the model file is not UTF-8 Python text (byte "
                         f"{e.start})") from None
    try:       # the bytes hashed are the bytes run: compiled from ``source``, not read again
        exec(compile(source, path, "exec"), module.__dict__)
    except SyntaxError as e:
        where = f"line {e.lineno}: " if e.lineno else ""
        raise InputError(f"{path}: {where}the model file does not parse ({e.msg})") from None
    except KeyboardInterrupt:
        raise
    except BaseException as e:          # its own sys.exit() too: heli-id says, exits 1
        raise InputError(f"the model file {path} failed: {_where(e, path)}"
                         f"{_what(e)}") from None
    return module


def _where(e: BaseException, path: str) -> str:
    line = next((fr.lineno for fr in reversed(traceback.extract_tb(e.__traceback__))
                 if os.path.abspath(fr.filename) == os.path.abspath(path)), None)
    return f"line {line}: " if line else ""


def _what(e: BaseException) -> str:
    if isinstance(e, SystemExit):
        return f"it called sys.exit({e.code!r})"
    return f"{type(e).__name__}: {e}"


def _names(path: str, module, key: str, allow_empty: bool = False) -> list[str]:
    v = getattr(module, key, None)
    if not isinstance(v, (list, tuple)) or not all(isinstance(s, str) and s for s in v) \
            or (not v and not allow_empty):
        raise InputError(f"{path}: {key} must be a list of names")
    if len(set(v)) != len(v):
        raise InputError(f"{path}: {key} names one twice")
    return list(v)


def _param(path: str, name: str, d) -> ParamDecl:
    where = f"{path}: parameter '{name}'"
    if isinstance(d, bool) or not isinstance(d, (int, float, dict)):
        raise InputError(f"{where}: give a start value or a table {{value, lower, upper, "
                         "fixed, unit}")
    d = {"value": d} if not isinstance(d, dict) else dict(d)
    unknown = sorted(set(d) - {"value", "lower", "upper", "fixed", "unit"})
    if unknown:
        raise InputError(f"{where}: unknown key '{unknown[0]}' (value, lower, upper, fixed, unit)")
    try:
        p = ParamDecl(float(d["value"]), float(d.get("lower", -math.inf)),
                      float(d.get("upper", math.inf)), bool(d.get("fixed", False)),
                      str(d.get("unit", "1")))
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}: needs a numeric 'value' (and numeric bounds)") from None
    if not math.isfinite(p.value):
        raise InputError(f"{where}: the start value is not finite")
    if not p.lower <= p.upper:
        raise InputError(f"{where}: lower {p.lower:g} is above upper {p.upper:g}: the bounds "
                         "are [lower, upper]" if p.lower > p.upper else
                         f"{where}: its bounds [{p.lower:g}, {p.upper:g}] are not numbers")
    if not p.lower <= p.value <= p.upper:
        raise InputError(f"{where}: the start {p.value:g} lies outside its bounds "
                         f"[{p.lower:g}, {p.upper:g}]")
    return p


def _state_bounds(path: str, module, states) -> list[tuple[float, float]]:
    """STATE_BOUNDS = {STATE: (lower, upper) or {"lower": …, "upper": …}}: bounds on the
    initial states a fit estimates (unbounded where not given)."""
    raw = getattr(module, "STATE_BOUNDS", None) or {}
    if not isinstance(raw, dict):
        raise InputError(f"{path}: STATE_BOUNDS must be a table STATE -> (lower, upper)")
    out = [(-math.inf, math.inf)] * len(states)
    for name, b in raw.items():
        if name not in states:
            raise InputError(f"{path}: STATE_BOUNDS names '{name}', which is not a state "
                             f"(states: {', '.join(states)})")
        if isinstance(b, dict):
            bad = sorted(set(b) - {"lower", "upper"})
            if bad:
                raise InputError(f"{path}: STATE_BOUNDS '{name}': unknown key '{bad[0]}' "
                                 "(lower, upper)")
            b = (b.get("lower", -math.inf), b.get("upper", math.inf))
        try:
            lo, hi = b
            lo = -math.inf if lo is None else float(lo)
            hi = math.inf if hi is None else float(hi)
        except (TypeError, ValueError):
            raise InputError(f"{path}: STATE_BOUNDS '{name}': give (lower, upper) as numbers "
                             "(None for no bound)") from None
        if not lo < hi:
            raise InputError(f"{path}: STATE_BOUNDS '{name}': lower {lo:g} is not below "
                             f"upper {hi:g}")
        out[states.index(name)] = (lo, hi)
    return out


def _functions(path: str, module, states, inputs, outputs, params):
    """(f, h) as CasADi Functions of (x, u, p vector), their sizes checked."""
    import casadi as ca

    x, u = ca.SX.sym("x", len(states)), ca.SX.sym("u", len(inputs))
    pv = ca.SX.sym("p", len(params))
    pd = {n: pv[i] for i, n in enumerate(params)}
    if not callable(getattr(module, "ode", None)):
        raise InputError(f"{path}: defines no function ode(x, u, p)")
    try:
        xdot = ca.vertcat(module.ode(x, u, pd))
    except KeyboardInterrupt:
        raise
    except BaseException as e:
        raise InputError(f"the model file {path} failed: {_where(e, path)}ode(x, u, p): "
                         f"{_what(e)}") from None
    if xdot.numel() != len(states):
        raise InputError(f"{path}: ode returns {xdot.numel()} values for {len(states)} states")
    if callable(getattr(module, "output", None)):
        try:
            y = ca.vertcat(module.output(x, u, pd))
        except KeyboardInterrupt:
            raise
        except BaseException as e:
            raise InputError(f"the model file {path} failed: {_where(e, path)}output(x, u, "
                             f"p): {_what(e)}") from None
    else:
        missing = [o for o in outputs if o not in states]
        if missing:
            raise InputError(f"{path}: output '{missing[0]}' is not a state: define "
                             "output(x, u, p)")
        y = ca.vertcat(*[x[states.index(o)] for o in outputs])
    if y.numel() != len(outputs):
        raise InputError(f"{path}: output returns {y.numel()} values for {len(outputs)} outputs")
    return (ca.Function("model_ode", [x, u, pv], [ca.densify(xdot)]),
            ca.Function("model_output", [x, u, pv], [ca.densify(y)]))


def load_model(spec: str, base: str | None = None, sha256: str | None = None) -> ModelFile:
    """The model a name or path stands for (module docstring), checked; with ``sha256`` (a
    path a parameter file recorded) run only if its bytes have that SHA-256."""
    path = resolve(spec, base)
    with open(path, "rb") as fh:
        source = fh.read()
    if sha256 is not None and hashlib.sha256(source).hexdigest() != sha256:
        raise InputError(f"{path}: the model file changed since the fit (its SHA-256 is not "
                         f"the recorded {str(sha256)[:12]}…): give it with --model to run it")
    module = _import(path, source)
    states = _names(path, module, "STATES")
    inputs = _names(path, module, "INPUTS", allow_empty=True)
    outputs = _names(path, module, "OUTPUTS")
    raw = getattr(module, "PARAMETERS", None)
    if not isinstance(raw, dict) or not raw:
        raise InputError(f"{path}: PARAMETERS must be a table name -> start value (or "
                         "{value, lower, upper, fixed, unit})")
    params = {str(k): _param(path, str(k), v) for k, v in raw.items()}
    f, h = _functions(path, module, states, inputs, outputs, list(params))
    units = getattr(module, "STATE_UNITS", None)
    return ModelFile(path, spec, hashlib.sha256(source).hexdigest(), states, inputs, outputs,
                     params, f, h, getattr(module, "RIG_KIND", None),
                     list(units) if isinstance(units, (list, tuple)) else [""] * len(states),
                     _state_bounds(path, module, states))


def check_finite(model: ModelFile, x: np.ndarray, u: np.ndarray, p: np.ndarray,
                 where: str) -> None:
    """Refuse a model whose ẋ or y is not finite at a state the fit starts from."""
    xdot = np.array(model.f(x, u, p)).ravel()
    y = np.array(model.h(x, u, p)).ravel()
    for name, v in (("ode", xdot), ("output", y)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            what = model.states[bad[0]] if name == "ode" else model.outputs[bad[0]]
            raise InputError(f"{model.path}: {name} gives {v[bad[0]]} for '{what}' at {where} "
                             "(check divisions and square roots against the start values)")


# ------------------------------------------------------------------ the model on records
class Prepared(NamedTuple):
    """One record as the model names it: time, inputs, outputs, initial state and which of its
    states are estimated."""

    t: np.ndarray
    U: np.ndarray
    Y: np.ndarray
    x0: np.ndarray
    free: list[bool]
    label: str


X0_MODES = ("zero", "estimate", "data")


def prepare(model: ModelFile, records, x0: str, what: str = "a grey-box fit",
            p=None) -> list[Prepared]:
    """Each record's inputs and outputs (columns named as the model names them) and its initial
    state: ``zero`` every state 0 and fixed; ``estimate`` all estimated, those that are outputs
    started at their first measured value; ``data`` those taken from the data and held, the
    rest estimated (states read from outputs as :meth:`ModelFile.readings` says, at ``p``)."""
    out = []
    measured = model.readings(p)
    for rec in records:
        missing = [c for c in model.inputs + model.outputs if not rec.has(c)]
        if missing:
            raise InputError(f"{rec.label}: model {model.path} names column '{missing[0]}', "
                             f"which the data lack (columns: {', '.join(rec.columns)})")
        t = rec.uniform_time(20, what, any_rate=model.rig_kind is None)   # bundled: a rig
        U = np.column_stack([rec.signal(c) for c in model.inputs]) if model.inputs else \
            np.zeros((t.size, 0))
        Y = np.column_stack([rec.signal(c) for c in model.outputs])
        x = np.zeros(len(model.states))
        if x0 != "zero":
            x = model.states_from(Y[0], x, measured)
        free = [x0 == "estimate" or (x0 == "data" and i not in measured)
                for i in range(len(model.states))]
        out.append(Prepared(t, U, Y, x, free, rec.label))
    return out


def substeps_for(model: ModelFile, preps: list[Prepared], p: np.ndarray,
                 limit: int = 64) -> int:
    """RK4 substeps per sample so that h·|λ| ≤ 0.5 for the fastest eigenvalue λ of ∂f/∂x along
    the records (50 points each, measured states from the outputs): RK4 is then accurate far
    below the measurement noise, and never near its stability edge (|hλ| ≈ 2.8)."""
    points = []
    readings = model.readings(p)
    for pr in preps:
        idx = np.unique(np.linspace(0, pr.t.size - 1, 50).astype(int))
        for k in idx:
            points.append((model.states_from(pr.Y[k], pr.x0, readings), pr.U[k]))
    return substeps_at(model, points, p, max(float(pr.t[1] - pr.t[0]) for pr in preps), limit)


def substeps_at(model: ModelFile, points, p: np.ndarray, dt: float, limit: int = 64) -> int:
    """The RK4 substeps of :func:`substeps_for` at given (state, input) points."""
    import casadi as ca

    x, u = ca.SX.sym("x", len(model.states)), ca.SX.sym("u", len(model.inputs))
    pv = ca.SX.sym("p", len(p))
    jac = ca.Function("model_jacobian", [x, u, pv], [ca.jacobian(model.f(x, u, pv), x)])
    fastest = 0.0
    for xi, ui in points:
        A = np.array(jac(xi, ui, p))
        if not np.all(np.isfinite(A)):
            continue             # the engine says where the model stops being finite
        lam = np.linalg.eigvals(A)
        if np.all(np.isfinite(lam)):
            fastest = max(fastest, float(np.max(np.abs(lam))) * dt)
    return int(min(limit, max(1, math.ceil(fastest / 0.5))))


def parameter_values(model: ModelFile, params) -> tuple[dict[str, float], list[str]]:
    """The model's parameter values from a parameter file (a ``fit greybox -o`` file), and the
    names it lacks (their start values from the model file are used)."""
    vals, missing = {}, []
    for k, d in model.parameters.items():
        if k in params:
            vals[k] = params.value(k)
        else:
            vals[k] = d.value
            if not d.fixed:
                missing.append(k)
    return vals, missing


_MODELS: dict = {}


def model_for(spec: str, sha256: str | None = None):
    """The model a --model names, loaded once per file content (with ``sha256``: only that
    content, :func:`load_model`)."""
    path = resolve(spec)
    with open(path, "rb") as fh:
        key = (path, hashlib.sha256(fh.read()).hexdigest())
    if key not in _MODELS or (sha256 is not None and key[1] != sha256):
        model = load_model(spec, sha256=sha256)
        _MODELS[(path, model.sha256)] = model
        return model
    return _MODELS[key]
