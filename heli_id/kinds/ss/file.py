"""A state-space model in a parameter file, and its simulation on other records.

``[matrices.A]``, ``B``, ``C``, ``D`` (``K``: PEM), ``x0`` (the first estimation record's
initial state; ``x0_r2`` … for the others), ``u0`` (the inputs' operating point: the model
sees u − u0), ``y0`` (the output offset), ``delay`` [s] per input: each with ``value``,
``unit``, ``stderr`` (canonical form: 0 where the form fixes an entry), ``rows`` and
``columns`` (state, input and output names). ``A`` also carries ``time`` (continuous or
discrete; anything else is refused) and ``Ts`` [s], the sample time the model was fitted at
(and, discrete, lives at). The canonical form's ``[parameters]`` (``a0_x1``, ``B_x1_u1``, …)
must agree with the matrices' entries they are (:func:`repeated_parameters`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.errors import InputError
from heli_id.kinds import ss
from heli_id.kinds.ss import subspace as sub


@dataclass(frozen=True, kw_only=True)
class StoredModel:
    model: ss.Model
    inputs: list[str]
    outputs: list[str]
    u0: np.ndarray
    delays_s: np.ndarray
    x0_fit: np.ndarray | None


def _mat(value, unit, stderr=None, rows=None, columns=None, **extra) -> dict:
    d = {"value": np.asarray(value, float).tolist(), "unit": unit}
    if stderr is not None:
        d["stderr"] = np.asarray(stderr, float).tolist()
    if rows is not None:
        d["rows"] = list(rows)
    if columns is not None:
        d["columns"] = list(columns)
    return {**d, **extra}


def to_matrices(model: ss.Model, se: ss.Model, *, inputs, outputs, u0, delays_s,
                units_text: dict[str, str]) -> dict[str, dict]:
    """The parameter file's matrices of a fitted model (``se``: standard errors laid out)."""
    S = model.setup
    states = [f"x{i + 1}" for i in range(S.n)]
    out = {"A": _mat(model.A, units_text["A"], se.A, states, states,
                     time="continuous" if S.continuous else "discrete", Ts=S.Ts),
           "B": _mat(model.B, units_text["B"], se.B, states, inputs),
           "C": _mat(model.C, units_text["C"], se.C, outputs, states),
           "D": _mat(model.D, units_text["D"], se.D, outputs, inputs)}
    if S.pem:
        out["K"] = _mat(model.K, units_text["K"], se.K, states, outputs,
                        note="discrete innovations gain at Ts")
    for r, (x, s) in enumerate(zip(model.x0, se.x0)):
        out["x0" if r == 0 else f"x0_r{r + 1}"] = _mat(x, "state units (see C)", s, states)
    out["u0"] = _mat(u0, "input units", None, None, inputs)
    out["y0"] = _mat(model.offset, "output units", se.offset, outputs)
    out["delay"] = _mat(delays_s, "s", None, None, inputs)
    return out


def _get(mats, key, path):
    if key not in mats:
        raise InputError(f"{path}: no [matrices.{key}]: not a state-space parameter file "
                         "(fit ss writes one)")
    return np.asarray(mats[key]["value"], float)


MAX_STATES = 200        # a stored model's order (fit ss reaches a few dozen at most)


def _shapes(mats: dict, path: str) -> tuple[np.ndarray, ...]:
    """A, B, C, D of a stored model in their shapes: A n×n (1 ≤ n ≤ MAX_STATES), B n×m,
    C l×n, D l×m, and K n×l, x0 n, u0 and delay m (≥ 0), y0 l; one line naming the first
    matrix that is not (the values are finite: :func:`heli_id.io.params.read_params`)."""
    A, B, C, D = (np.atleast_2d(_get(mats, k, path)) for k in "ABCD")
    n = A.shape[0]
    if A.ndim != 2 or A.shape != (n, n) or not 1 <= n <= MAX_STATES:
        raise InputError(f"{path}: [matrices.A] is {list(A.shape)}: the state matrix is square, "
                         f"n×n with 1 to {MAX_STATES} states")
    m, l = B.shape[-1], C.shape[0]
    want = {"B": (n, m), "C": (l, n), "D": (l, m), "K": (n, l), "x0": (n,), "u0": (m,),
            "y0": (l,), "delay": (m,)}
    for key, shape in want.items():
        if key not in mats:
            continue
        v = np.asarray(mats[key]["value"], float)
        v = np.atleast_2d(v) if len(shape) == 2 else v
        if v.shape != shape:
            raise InputError(f"{path}: [matrices.{key}] is {list(v.shape)}, not {list(shape)}: "
                             f"{n} states, {m} inputs, {l} outputs (A, B, C)")
    if "delay" in mats and np.any(np.asarray(mats["delay"]["value"], float) < 0):
        raise InputError(f"{path}: [matrices.delay]: a delay is zero or positive")
    time = mats["A"].get("time", "continuous")
    if time not in ("continuous", "discrete"):
        raise InputError(f"{path}: [matrices.A] time = {time!r}: the model's time is "
                         "continuous or discrete")
    Ts = mats["A"].get("Ts", 0.0)
    if isinstance(Ts, bool) or not isinstance(Ts, (int, float)) or not 0 <= Ts < 1e6 or (
            mats["A"].get("time") == "discrete" and not Ts > 0):
        raise InputError(f"{path}: [matrices.A] Ts = {Ts!r}: the sample time is a positive "
                         "number of seconds")
    return A, B, C, D


def from_matrices(mats: dict, path: str = "the parameter file") -> StoredModel:
    A, B, C, D = _shapes(mats, path)
    info = mats["A"]
    cont = info.get("time", "continuous") == "continuous"
    K = np.asarray(mats["K"]["value"], float) if "K" in mats else None
    S = ss.Setup(n=A.shape[0], m=B.shape[1], l=C.shape[0], Ts=float(info.get("Ts", 0.0)),
                 continuous=cont, pem=False, x0=True, offset=True, direct=True)
    y0 = np.asarray(mats.get("y0", {}).get("value", np.zeros(S.l)), float)
    model = ss.Model(setup=S, A=A, B=B, C=C, D=D, K=K, x0=[], offset=y0)
    inputs = list(mats["B"].get("columns") or [f"u{j + 1}" for j in range(S.m)])
    outputs = list(mats["C"].get("rows") or [f"y{j + 1}" for j in range(S.l)])
    x0 = np.asarray(mats["x0"]["value"], float) if "x0" in mats else None
    u0 = np.asarray(mats.get("u0", {}).get("value", np.zeros(S.m)), float)
    d = np.asarray(mats.get("delay", {}).get("value", np.zeros(S.m)), float)
    return StoredModel(model=model, inputs=inputs, outputs=outputs, u0=u0, delays_s=d,
                       x0_fit=x0)


def repeated_parameters(stored: StoredModel, parameters: dict, path: str) -> None:
    """The canonical form's parameters (:func:`heli_id.kinds.ss.canonical.canonical_names`:
    ``pole_x1`` = A11, a pair's ``a0_x1`` = −A21, ``a1_x1`` = −A22, ``B_x1_u``, ``C_y_x1``,
    ``D_y_u``, ``K_x1_y``) agree with the matrices' entries (:func:`check_repeated`)."""
    from heli_id.kinds.base import check_repeated

    m = stored.model
    ins, outs, n = stored.inputs, stored.outputs, m.A.shape[0]
    where = {f"pole_x{q + 1}": ("A", (q, q), 1) for q in range(n)}
    where.update({f"a0_x{q + 1}": ("A", (q + 1, q), -1) for q in range(n - 1)})
    where.update({f"a1_x{q + 1}": ("A", (q + 1, q + 1), -1) for q in range(n - 1)})
    where.update({f"B_x{i + 1}_{u}": ("B", (i, j), 1) for i in range(n)
                  for j, u in enumerate(ins)})
    where.update({f"C_{y}_x{i + 1}": ("C", (a, i), 1) for i in range(n)
                  for a, y in enumerate(outs)})
    where.update({f"D_{y}_{u}": ("D", (a, j), 1) for a, y in enumerate(outs)
                  for j, u in enumerate(ins)})
    if m.K is not None:
        where.update({f"K_x{i + 1}_{y}": ("K", (i, a), 1) for i in range(n)
                      for a, y in enumerate(outs)})
    mats = {"A": m.A, "B": m.B, "C": m.C, "D": m.D, "K": m.K}
    check_repeated(path, [(name, p.value, key, ij, sign * np.atleast_2d(mats[key])[ij])
                          for name, p in parameters.items() if name in where
                          for key, ij, sign in [where[name]]])


def at_sample_time(stored: StoredModel, Ts: float, label: str) -> ss.Model:
    """The model at a record's sample time (a continuous model is discretised there; a
    discrete one only at its own)."""
    m = stored.model
    S = m.setup
    if not S.continuous and abs(Ts - S.Ts) > 1e-6 * S.Ts:
        raise InputError(f"{label}: sample time {Ts:g} s differs from the discrete model's "
                         f"{S.Ts:g} s")
    setup = ss.Setup(n=S.n, m=S.m, l=S.l, Ts=Ts if S.continuous else S.Ts,
                     continuous=S.continuous, x0=True, offset=True, direct=True)
    return ss.Model(setup=setup, A=m.A, B=m.B, C=m.C, D=m.D, offset=m.offset)


def simulate_record(model: ss.Model, u: np.ndarray, y: np.ndarray, x0: str,
                    x0_fit: np.ndarray | None) -> np.ndarray:
    """Simulated outputs on (u − u0, delays applied) from the initial state: ``estimate``
    (least squares on this record: it enters linearly), ``fit`` (the stored one), ``zero``."""
    with np.errstate(over="ignore", invalid="ignore"):   # an overflow is refused by the caller
        sysd = model.discrete()
        free = sub.simulate(sysd, u) + model.offset
        if x0 == "zero" or not np.all(np.isfinite(free)):
            return free
        if x0 == "fit":
            if x0_fit is None:
                raise InputError("--x0 fit: the parameter file stores no fitted initial state")
            return sub.simulate(sysd, u, x0_fit) + model.offset
        O = sub.power_stack(sysd.A, sysd.C, u.shape[0])
        bad = ~np.all(np.isfinite(O), axis=1).reshape(y.shape).any(axis=1)
        if bad.any():                   # the free response overflows from that sample on
            free[int(np.argmax(bad)):] = np.nan
            return free
        x = np.linalg.lstsq(O, (y - free).ravel(), rcond=None)[0]
        return free + (O @ x).reshape(y.shape)
