"""Where a grey-box model stops being finite: the first sample, the function (ode or output),
the state or output, and the variable of the derivative, at which a value or a sensitivity
becomes NaN or infinite.

The engine's Jacobian comes from derivatives of the model's ode and output
(:mod:`heli_id.solvers.greybox.sensitivity`): a model finite in value but not in derivative
(a square root at 0, ``-k*sqrt(x)`` started from rest) is as unusable as one that is NaN, and
later in the record as much as at its start. Along the simulation at the start, and along
the states the data give (what multiple shooting starts its nodes from), this finds the
first point where ẋ, y, ∂ẋ/∂x, ∂ẋ/∂p, ∂y/∂x or ∂y/∂p is not finite, with the states there. A
simulation that merely grows without bound (a poor start of an unstable model) is not the
model's fault and is not reported here: the engine lifts it to multiple shooting.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from heli_id.errors import FitError

#: a state beyond this is overflow of a diverging simulation, not the model's domain
OVERFLOW = 1e12


class NotFinite(NamedTuple):
    """The first non-finite value or derivative of one model function."""

    function: str          # "ode" or "output"
    name: str              # the state (ode) or output (output) whose value or derivative
    wrt: str | None        # the state or parameter of the derivative; None: the value itself
    value: float           # nan, inf or -inf
    record: str
    t: float
    states: dict[str, float]
    source: str            # "simulation" or "data"
    in_step: bool = False  # found in an RK4 stage of the step from t (not at t itself)

    def text(self) -> str:
        """One line: what, where, and what to do."""
        what = f"{self.function} gives {self.value} for '{self.name}'" if self.wrt is None \
            else (f"{self.function}'s derivative of '{self.name}' with respect to "
                  f"'{self.wrt}' is {self.value}")
        if self.in_step:
            what += " within the integration step"
        at = ", ".join(f"{k} = {v:.4g}" for k, v in self.states.items())
        src = "the simulation from the start" if self.source == "simulation" else \
            "the states the data give"
        when = "from" if self.in_step else "at"
        return (f"{what} {when} t = {self.t:.6g} s of {self.record} ({src}: {at}); the fit "
                "needs finite values and derivatives along the record: keep square roots, "
                "logarithms and divisions inside their domain there (e.g. "
                "ca.sqrt(ca.fmax(x, 0) + 1e-6))")


class ModelNotFinite(FitError):
    """A model function non-finite at a finite state of the record (:class:`NotFinite`)."""

    def __init__(self, where: NotFinite):
        super().__init__(where.text())
        self.where = where


def _point_functions(f, h, nx: int, nu: int, npar: int):
    """f, h and their Jacobians in x and p at one point, as one CasADi Function."""
    import casadi as ca

    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", npar)
    fx, y = f(x, u, p), h(x, u, p)
    outs = [fx, ca.vec(ca.jacobian(fx, x)), ca.vec(ca.jacobian(fx, p)),
            y, ca.vec(ca.jacobian(y, x)), ca.vec(ca.jacobian(y, p))]
    return ca.Function("model_point", [x, u, p], [ca.densify(o) for o in outs])


class Names(NamedTuple):
    states: Sequence[str]
    outputs: Sequence[str]
    params: Sequence[str]


def first_at_points(fn, X: np.ndarray, U: np.ndarray, p: np.ndarray, names: Names):
    """The first row k of the points (X, U) where a value or derivative is not finite, as
    (k, function, name, wrt, value); None when all are finite."""
    N = X.shape[0]
    if N == 0:
        return None
    with np.errstate(all="ignore"):
        outs = [np.array(o) for o in fn.map(N)(X.T, U.T, np.tile(p, (N, 1)).T)]
    bad = np.ones(N, bool)
    for o in outs:
        bad &= np.all(np.isfinite(o), axis=0)
    if bad.all():
        return None
    k = int(np.argmin(bad))
    nx, ny = len(names.states), len(names.outputs)
    # value first, then derivatives in x, then in p; the ode before the output
    labels = (("ode", names.states, None), ("ode", names.states, names.states),
              ("ode", names.states, names.params), ("output", names.outputs, None),
              ("output", names.outputs, names.states), ("output", names.outputs, names.params))
    for o, (func, rows, cols) in zip(outs, labels):
        col = o[:, k]
        i = np.flatnonzero(~np.isfinite(col))
        if i.size:
            n_rows = nx if func == "ode" else ny
            j = int(i[0])
            name = rows[j % n_rows]
            wrt = None if cols is None else cols[j // n_rows]
            return k, func, name, wrt, float(col[j])
    return None


def find_not_finite(f, h, records, pieces, names: Names, states, data_states=None):
    """The first :class:`NotFinite` along each record's simulated ``states`` (N×nx, at the
    records' ``pieces`` (p, x0)), then along ``data_states`` (per record N×nx, NaN where the
    data say nothing: filled from the simulation); None when the model is finite there (or
    the simulation only overflows)."""
    nx, nu = len(names.states), records[0].u.shape[1]
    fn = _point_functions(f, h, nx, nu, len(names.params))
    for r, (rec, (p, _), X) in enumerate(zip(records, pieces, states)):
        finite = np.all(np.isfinite(X), axis=1)
        n_ok = int(np.argmin(finite)) if not finite.all() else X.shape[0]
        hit = first_at_points(fn, X[:n_ok], rec.u[:n_ok], p, names)
        if hit is None and n_ok < X.shape[0] and n_ok > 0 and \
                np.max(np.abs(X[n_ok - 1])) < OVERFLOW:
            # a finite state stepped to a non-finite one: an RK4 stage left the ode's domain
            j = int(np.flatnonzero(~np.isfinite(X[n_ok]))[0])
            return _located((n_ok - 1, "ode", names.states[j], None, float(X[n_ok, j])), rec,
                            X, names, "simulation")._replace(in_step=True)
        if hit is not None:
            return _located(hit, rec, X, names, "simulation")
        if data_states is not None:
            Xd = np.where(np.isfinite(data_states[r]), data_states[r], np.nan_to_num(X))
            hit = first_at_points(fn, Xd, rec.u, p, names)
            if hit is not None:
                return _located(hit, rec, Xd, names, "data")
    return None


def _located(hit, rec, X, names: Names, source: str) -> NotFinite:
    k, func, name, wrt, value = hit
    return NotFinite(func, name, wrt, value, rec.label or "the record", float(rec.t[k]),
                     dict(zip(names.states, map(float, X[k]))), source)
