"""Quanser Kalman filter tuning → Q_d (the diagonal of the discrete process noise).

From one log holding encoders (pitch, elev, travel), the IMU (gyro, acc) and the inputs
(v_f, v_b): the discrete Kalman filter of the linearised model (states [p, e, λ, ṗ, ė, λ̇],
p'' = K1·Ṽd, e'' = K2·(Vs − V_hover), λ'' = K3·p, discretised exactly at the log's step) uses the
IMU measurements only, z = [p_acc, e_acc, ṗ, ė, λ̇] with covariance R_d (from ``imu-noise``,
else estimated from the log) and the gyro biases of ``imu-noise`` removed (travel is seen
only through its rate: an uncorrected bias is a drift no Qd can tune away), and corrects only
at samples where the IMU has new data. The
diagonal of Qd is chosen, on a log10 scale within ``--log-bounds``, to minimise the mean
squared error between the filter's angles and the encoder angles, by L-BFGS-B with the exact
gradient (the filter is one CasADi function over the record), from the given start and a
decade either side. The initial state is the
encoders' first angles with zero rates; the initial covariance that of one measurement.
Reported: the MSE with the starting Qd and with the tuned one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option
from heli_id.report.figures import Figure, Series, Table
from heli_id.experiments.quanser.imu_noise import measurement_vector
from heli_id.experiments.quanser.common import elevation, voltages
from heli_id.solvers.signals.noise import difference_sigma

STATE = ["p", "e", "lambda", "p_rate", "e_rate", "lambda_rate"]


def discretise(K1, K2, K3, dt):
    from scipy.linalg import expm

    A = np.zeros((6, 6))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[5, 0] = K3
    B = np.zeros((6, 2))
    B[3, 0] = K1
    B[4, 1] = K2
    M = np.zeros((8, 8))
    M[:6, :6], M[:6, 6:] = A * dt, B * dt
    E = expm(M)
    return E[:6, :6], E[:6, 6:]


def filter_function(Ad, Bd, R, N):
    """CasADi function (log10 q[6], U[2×N], Z[5×N], flag[N], Y[3×N], x0, P0) → MSE."""
    import casadi as ca

    H = np.zeros((5, 6))
    H[0, 0] = H[1, 1] = H[2, 3] = H[3, 4] = H[4, 5] = 1.0
    x = ca.SX.sym("x", 6)
    P = ca.SX.sym("P", 6, 6)
    acc = ca.SX.sym("acc")
    u, z, fl, y = ca.SX.sym("u", 2), ca.SX.sym("z", 5), ca.SX.sym("f"), ca.SX.sym("y", 3)
    lq = ca.SX.sym("lq", 6)
    Q = ca.diag(10 ** lq)
    xp = ca.mtimes(Ad, x) + ca.mtimes(Bd, u)
    Pp = ca.mtimes([Ad, P, Ad.T]) + Q
    S = ca.mtimes([H, Pp, H.T]) + R
    Kg = ca.mtimes(Pp, ca.solve(S, H).T)
    xn = xp + fl * ca.mtimes(Kg, z - ca.mtimes(H, xp))
    Pn = Pp - fl * ca.mtimes([Kg, H, Pp])
    Pn = 0.5 * (Pn + Pn.T)
    err = xn[:3] - y
    accn = acc + ca.sumsqr(err)
    state = ca.vertcat(x, ca.vec(P), acc)
    state_n = ca.vertcat(xn, ca.vec(Pn), accn)
    step = ca.Function("kf", [state, ca.vertcat(u, z, fl, y), lq], [state_n])
    run = step.mapaccum("kf_run", N)
    W = ca.MX.sym("W", 11, N)
    s0 = ca.MX.sym("s0", 6 + 36 + 1)
    lqm = ca.MX.sym("lq", 6)
    out = run(s0, W, lqm)
    mse = out[-1, -1] / (3 * N)
    f = ca.Function("mse", [lqm, s0, W], [mse])
    g = ca.Function("mse_grad", [lqm, s0, W], [mse, ca.gradient(mse, lqm)])
    est = ca.Function("est", [lqm, s0, W], [out[:6, :]])
    return f, g, est


class KalmanTune(Experiment):
    name = "kalman-tune"
    rig_kind = "quanser"
    summary = "Kalman filter process noise Q_d tuned against the encoders"
    no_start = "its start is --q-start"
    listing = 140                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "kalman": ("heli-id fit kalman-tune {Q}flight.csv --params {QRIG} -o kalman.toml",
                   ("demo",)),
    }
    table_columns = ("t",)
    options = (
        Option("q_start", float, -4.0, "starting log10 of every Qd diagonal entry"),
        Option("log_bounds", str, "-12:2", "bounds of log10 Qd, LOW:HIGH"),
    )

    def needs(self, options):
        return ("K1", "K2", "K3", "V_hover")

    def uses(self, options):
        return ("e_offset", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z")

    def gives(self, options):
        return ()

    def _fit(self, records, upstream, options, init):
        rec = self.one_record(records, "flight log")
        log = filter_inputs(rec, upstream)
        try:
            lo, hi = (float(v) for v in options["log_bounds"].split(":"))
        except ValueError:
            raise InputError(f"kalman-tune: --log-bounds {options['log_bounds']!r}: LOW:HIGH") from None
        f, g, est = filter_function(log.Ad, log.Bd, log.R, log.t.size)
        q0 = np.full(6, options["q_start"])
        mse0 = float(f(q0, log.s0, log.W))

        def fun(q):
            v, gr = g(q, log.s0, log.W)
            return float(v), np.array(gr).ravel()
        sol = tune(fun, q0, lo, hi)
        q, mse1 = sol.x, float(sol.fun)
        at_bound = [STATE[i] for i in range(6) if q[i] <= lo + 1e-6 or q[i] >= hi - 1e-6]
        diags = {"mse_start_rad2": mse0, "mse_tuned_rad2": mse1,
                 "rmse_start_deg": math.degrees(math.sqrt(mse0)),
                 "rmse_tuned_deg": math.degrees(math.sqrt(mse1)),
                 "Qd_diagonal": (10 ** q).tolist(), "log10_Qd": q.tolist(), "R_source": log.r_src,
                 "imu_updates": int(log.flag.sum()), "optimizer": "L-BFGS-B, exact gradient",
                 "converged": bool(sol.success), "iterations": int(sol.nit)}
        notes = [f"MSE {mse0:.3g} rad² with the starting Qd, {mse1:.3g} rad² tuned (RMS "
                 f"{math.degrees(math.sqrt(mse0)):.2f}° → {math.degrees(math.sqrt(mse1)):.2f}°)"]
        figs = estimate_figures(log.t, log.Y, np.array(est(q0, log.s0, log.W)).T,
                                np.array(est(q, log.s0, log.W)).T)
        table = Table("Qd diagonal", ["state", "log10 Qd", "Qd"],
                      [[s_, float(v), float(10 ** v)] for s_, v in zip(STATE, q)])
        return ExperimentResult(experiment=self.name, parameters={}, diagnostics=diags,
                                matrices={"Q_d": {"value": np.diag(10 ** q).tolist(),
                                                  "unit": "state units^2", "names": STATE}},
                                warnings=[f"log10 Qd of {', '.join(at_bound)} at its bound"]
                                if at_bound else [], notes=notes, figures=figs, tables=[table],
                                upstream_used=self.upstream_used(upstream, {}))


class FilterLog(NamedTuple):
    t: np.ndarray
    Y: np.ndarray           # encoder angles [p, e, λ]
    W: np.ndarray           # the filter's per-sample data [u; z; flag; y]
    flag: np.ndarray        # 1 where the IMU has a new sample
    Ad: np.ndarray
    Bd: np.ndarray
    R: np.ndarray
    r_src: str
    s0: np.ndarray          # initial filter state [x0, vec P0, 0]


def filter_inputs(rec, upstream) -> FilterLog:
    """The discretised model, the IMU measurements (gyro biases removed), their covariance
    (imu-noise's R_d, else from the log's sample-to-sample scatter) and the initial state."""
    t = rec.uniform_time(100)
    vf, vb = voltages(rec)
    bias = [upstream.value(f"gyro_bias_{c}") if f"gyro_bias_{c}" in upstream else 0.0
            for c in "xyz"]
    Z = measurement_vector(rec, bias)
    Y = np.column_stack([rec.signal("pitch"), elevation(rec, upstream), rec.signal("travel")])
    imu = np.column_stack([rec.signal(f"gyro_{c}") for c in "xyz"] +
                          [rec.signal(f"acc_{c}") for c in "xyz"])
    flag = np.r_[1.0, np.any(np.diff(imu, axis=0) != 0, axis=1).astype(float)]
    K = {k: upstream.value(k) for k in ("K1", "K2", "K3", "V_hover")}
    Ad, Bd = discretise(K["K1"], K["K2"], K["K3"], float(t[1] - t[0]))
    U = np.column_stack([vf - vb, vf + vb - K["V_hover"]])
    if "R_d" in upstream.matrices:
        R = np.asarray(upstream.matrices["R_d"]["value"], float)
        r_src = "imu-noise R_d"
    else:
        R = np.diag(np.maximum([difference_sigma(c) ** 2 for c in Z[flag.astype(bool)].T], 1e-12))
        r_src = "estimated from the log's sample-to-sample scatter"
    if R.shape != (5, 5):
        raise InputError(f"kalman-tune: R_d must be 5×5 (p_acc, e_acc, three rates), is "
                         f"{R.shape}")
    x0 = np.r_[Y[0], 0, 0, 0]
    P0 = np.diag(np.r_[np.diag(R)[:2], np.diag(R)[1], np.diag(R)[2:]])
    W = np.vstack([U.T, Z.T, flag[None, :], Y.T])
    return FilterLog(t, Y, W, flag, Ad, Bd, R, r_src, np.r_[x0, P0.ravel(order="F"), 0.0])


def tune(fun, q0, lo, hi):
    """L-BFGS-B with the exact gradient from a deterministic multi-start: the given start,
    then a decade lower and higher; the best."""
    from scipy.optimize import minimize

    sols = [minimize(fun, np.clip(q0 + d, lo, hi), jac=True, method="L-BFGS-B",
                     bounds=[(lo, hi)] * 6) for d in (0.0, -2.0, 2.0)]
    sol = min(sols, key=lambda s_: s_.fun if np.isfinite(s_.fun) else np.inf)
    if not np.isfinite(sol.fun):
        raise FitError("kalman-tune: the filter diverged; check K1-K3, V_hover and R_d")
    return sol


def estimate_figures(t, Y, Xh0, Xh) -> list[Figure]:
    return [Figure(f"estimate_{name}", "t [s]", f"{name} [rad]",
                   [Series(t, Y[:, i], "encoder"), Series(t, Xh0[:, i], "start Qd", "dashed"),
                    Series(t, Xh[:, i], "tuned Qd", "dashed")],
                   caption=f"{name}: Kalman estimate from the IMU against the encoder")
            for i, name in enumerate(("pitch", "elev", "travel"))]
