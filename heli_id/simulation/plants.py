"""The identified models as plants a closed loop (:mod:`heli_id.simulation.control`) can drive: the CE150's
nonlinear model of a merged parameter file, its linearisation at an operating point, a model
file's ODE, and the stored model of a linear kind (``fit tf``, ``arx``, ``ss``:
:func:`plant_of`). Each steps one
sample with its inputs held (zero-order hold) and starts settled at the log's first sample."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from heli_id.errors import InputError
from heli_id.models import ce150


class CE150Plant:
    """The nonlinear CE150 model (``spec/ce150.md``) of a :class:`heli_id.models.rig.RigModel`:
    inputs u1, u2 [MU]; outputs y_elev, y_azim [MU]; RK4 with 4 substeps per sample."""

    inputs = ("u1", "u2")
    outputs = ("y_elev", "y_azim")

    def __init__(self, rig, dt: float):
        import casadi as ca

        self.vals = ce150.complete(rig.values)
        self.config = rig.config
        self.p = ce150.param_vector(self.vals)
        self._F = ce150.rk4_step(rig.config, round(dt, 12), 4)
        self._h = ce150.dynamics(rig.config)
        self._d = ca.DM.zeros(2)

    def start(self, u0, y0: Mapping[str, float]) -> np.ndarray:
        """Angles from the first logged outputs (rates 0), lags settled at the first inputs."""
        v = self.vals
        elev = (y0["y_elev"] - v["y_elev0"]) / v["k_elev"] if "y_elev" in y0 else \
            ce150.equilibrium(v, u1=float(u0[0]), config=self.config)["elev"]
        azim = (y0["y_azim"] - v["y_azim0"]) / v["k_azim"] if "y_azim" in y0 else 0.0
        return ce150.state(elev=elev, azim=azim, u1=float(u0[0]), u2=float(u0[1]))

    def step(self, x, u) -> np.ndarray:
        return np.array(self._F(x, np.clip(u, -1, 1), self.p, self._d)).ravel()

    def output(self, x, u) -> np.ndarray:
        return np.array(self._h(x, np.clip(u, -1, 1), self.p, self._d)[1]).ravel()


class LinearPlant:
    """A linear model ẋ = A·δx + B·δu, y = ȳ + C·δx + D·δu about an equilibrium (x̄, ū, ȳ),
    discretised exactly (ZOH) at the sample time."""

    def __init__(self, A, B, C, D, xbar, ubar, ybar, dt: float, inputs, outputs):
        from scipy.signal import cont2discrete

        self.Ad, self.Bd, self.C, self.D, _ = cont2discrete((A, B, C, D), dt, method="zoh")
        self.xbar, self.ubar, self.ybar = (np.asarray(v, float) for v in (xbar, ubar, ybar))
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self._start_from = None

    def start(self, u0, y0) -> np.ndarray:
        """The deviation state whose outputs are the first logged ones, at rest (least squares
        over the states: δx with C·δx = y0 − ȳ and A·δx + B·δu0 = 0 when it can be met)."""
        dy = np.array([y0.get(n, yb) for n, yb in zip(self.outputs, self.ybar)]) - self.ybar
        du = np.asarray(u0, float) - self.ubar
        n = self.Ad.shape[0]
        M = np.vstack([self.C, self.Ad - np.eye(n)])
        rhs = np.r_[dy - self.D @ du, -self.Bd @ du]
        return np.linalg.lstsq(M, rhs, rcond=None)[0]

    def step(self, x, u) -> np.ndarray:
        return self.Ad @ x + self.Bd @ (np.asarray(u, float) - self.ubar)

    def output(self, x, u) -> np.ndarray:
        return self.ybar + self.C @ x + self.D @ (np.asarray(u, float) - self.ubar)


def linearised_ce150(rig, u1: float, dt: float) -> LinearPlant:
    """The CE150 model linearised at the equilibrium of the main command u1 (the log's mean
    operating point), all nine states kept (the fixed axes' rows are zero)."""
    vals = ce150.complete(rig.values)
    eq = ce150.equilibrium(vals, u1=u1, config=rig.config)
    A, B, C, D = ce150.linearize(vals, eq["x"], eq["u"], rig.config)
    ybar = np.array(ce150.dynamics(rig.config)(eq["x"], eq["u"], ce150.param_vector(vals),
                                               np.zeros(2))[1]).ravel()
    return LinearPlant(A, B, C, D, eq["x"], eq["u"], ybar, dt, ce150.INPUTS, ce150.OUTPUTS)


def plant_of(model, dt: float) -> LinearPlant:
    """A stored model of a linear kind (:mod:`heli_id.kinds`: tf, arx, ss) as a plant about
    its operating point; another kind is refused in one line."""
    if not hasattr(model, "state_space"):
        raise InputError(f"{model.path}: a {model.kind} model: the loop compares models of a "
                         "linear kind (fit tf, arx, ss)")
    A, B, C, D, xbar, ubar, ybar = model.state_space()
    return LinearPlant(A, B, C, D, xbar, ubar, ybar, dt, model.inputs, model.outputs)


class ModelFilePlant:
    """A model file's ODE (:mod:`heli_id.models.modelfile`) with parameter values: inputs and
    outputs as the file names them; RK4 with the substeps its fastest eigenvalue needs."""

    def __init__(self, model, values: Mapping[str, float], dt: float):
        self.model = model
        self.inputs, self.outputs = tuple(model.inputs), tuple(model.outputs)
        self.p = np.array([values[k] for k in model.param_names], float)
        self._dt = dt
        self._F = None

    def start(self, u0, y0: Mapping[str, float]) -> np.ndarray:
        """The states measured as outputs at their first logged values, the others 0."""
        from heli_id.models.integrate import rk4
        from heli_id.models.modelfile import substeps_at

        readings = {i: r for i, r in self.model.readings(self.p).items()
                    if self.model.outputs[r[0]] in y0}
        x = self.model.states_from([y0.get(o, 0.0) for o in self.model.outputs],
                                   np.zeros(len(self.model.states)), readings)
        n = substeps_at(self.model, [(x, np.asarray(u0, float))], self.p, self._dt)
        self._F = rk4(self.model.f, len(x), len(self.inputs), self.p.size, self._dt, n)
        return x

    def step(self, x, u) -> np.ndarray:
        return np.array(self._F(x, np.asarray(u, float), self.p)).ravel()

    def output(self, x, u) -> np.ndarray:
        return np.array(self.model.h(x, np.asarray(u, float), self.p)).ravel()
