"""The identified models as plants a closed loop (:mod:`heli_id.simulation.control`) can drive: the CE150's
nonlinear model of a merged parameter file, its linearisation at an operating point, and a
transfer function or ARX model from a ``fit tf`` or ``fit arx`` parameter file. Each steps one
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


def _ss(num, den):
    from scipy.signal import tf2ss

    return tf2ss(np.asarray(num, float), np.asarray(den, float))


def transfer_function_plant(path: str, dt: float) -> LinearPlant:
    """A ``fit tf`` (continuous num/den) or ``fit arx`` (discrete A, B at its own Ts) parameter
    file as a SISO plant about its operating point."""
    from heli_id.io.params import read_params

    ps = read_params(path)
    prov = next((p for p in reversed(ps.provenance)
                 if p.get("experiment") in ("tf", "arx")), None)
    if prov is None:
        raise InputError(f"{path}: neither a fit tf nor a fit arx parameter file")
    opts, diag = prov.get("options", {}), prov.get("diagnostics", {})
    u_name, y_name = str(opts.get("input", "u1")).split(",")[0], \
        str(opts.get("output", "y_elev")).split(",")[0]
    if prov["experiment"] == "tf":
        num, den = ps.matrices["num"]["value"], ps.matrices["den"]["value"]
        A, B, C, D = _ss(num, den)
        y_off = float(diag.get("output_offset", 0.0) or 0.0)
        return LinearPlant(A, B, C, D, np.zeros(A.shape[0]), [0.0], [y_off], dt, [u_name],
                           [y_name])
    return _arx_plant(path, ps, diag, u_name, y_name, dt)


def _arx_plant(path, ps, diag, u_name, y_name, dt) -> LinearPlant:
    """ARX A(z), B(z) at its sample time Ts: to continuous time through the matrix logarithm of
    its state-space form, then back to the loop's sample time."""
    from scipy.linalg import logm

    Aq = ps.matrices.get(f"arx_A_{y_name}", {}).get("value")
    Bq = ps.matrices.get(f"arx_B_{y_name}_{u_name}", {}).get("value")
    if Aq is None or Bq is None:
        raise InputError(f"{path}: no ARX polynomials for {y_name} from {u_name}")
    Ts = float(diag.get("Ts", dt))
    op = diag.get("operating_point", {})
    n = len(Aq) - 1
    b = np.r_[np.asarray(Bq, float), np.zeros(max(0, n + 1 - len(Bq)))][:n + 1]
    Ad, Bd, Cd, Dd = _ss(b, Aq)
    if np.any(np.abs(np.linalg.eigvals(Ad)) >= 1) or np.any(np.isclose(
            np.linalg.eigvals(Ad).real, 0) & np.isclose(np.linalg.eigvals(Ad).imag, 0)):
        raise InputError(f"{path}: the ARX model is unstable or has a pole at z = 0: it has "
                         "no continuous-time equivalent to put in a loop")
    Ac = np.real(logm(Ad)) / Ts
    Bc = np.linalg.solve(Ad - np.eye(n), Ac @ Bd)
    return LinearPlant(Ac, Bc, Cd, Dd, np.zeros(n), [float(op.get(u_name, 0.0))],
                       [float(op.get(y_name, 0.0))], dt, [u_name], [y_name])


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
