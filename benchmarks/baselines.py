"""The baselines heli-id is measured against (benchmarks/run.py), and a driver for whole-process
timings of each.

    python benchmarks/baselines.py scipy-body RECORD.csv TRUTH.toml
    python benchmarks/baselines.py expert-body RECORD.csv TRUTH.toml
    python benchmarks/baselines.py expert-lm-body RECORD.csv TRUTH.toml
    python benchmarks/baselines.py heli-body RECORD.csv TRUTH.toml
    python benchmarks/baselines.py scipy-greybox meas3b.csv
    python benchmarks/baselines.py scipy-hw pitch_may19_1.csv

- scipy-body: the obvious scipy approach to the body-dynamics fit, ``least_squares`` (TRF,
  finite differences) over ``solve_ivp`` single shooting of the elevation model with the
  motor lag, the input held; unknowns I, B, ψ0, ψ'0.
- expert-body: what a CasADi user writes by hand: RK4 at the sample time, full multiple
  shooting (a node per sample, initialised from the measured angle), IPOPT with the
  Gauss-Newton Hessian.
- expert-lm-body: the same model as a CasADi user writes it in about 60 lines: RK4 unrolled by
  ``mapaccum``, the exact Jacobian by AD, a numpy Levenberg-Marquardt (single shooting).
- heli-body: heli-id's engine as body-dynamics calls it, on the same record and start.
- scipy-greybox: ``least_squares`` (TRF, finite differences) over a numpy RK4 of the LAAS 3-DOF
  structure on the CTU log, from nlgreyest's start, x0 = 0, outputs weighted by 1/spread.
- scipy-hw: the issue-35 study's approach to ``fit hw`` on the 2-DOF lab's pitch log:
  ``least_squares`` (TRF, finite differences) over a dead zone, ``cont2discrete`` ZOH of a
  2-pole 1-zero block, ``lfilter``, and a lower/upper saturation, from rest, from one start
  (the thresholds at the voltage's median, the stops at the pitch's extremes, poles at
  ω = 1 rad/s, ζ = 0.5).

Every fit starts from I, B of the truth × 1.3 and × 0.7 (the body cases) and minimises the
same cost on the same RK4 discretisation (scipy-body: the exact ODE), so the costs at the
optimum agree to the solvers' tolerances. Each prints one line: seconds, cost, estimates.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


def load_csv(path):
    with open(path) as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    cols = [c.split(" [")[0] for c in lines[0].strip().split(",")]
    arr = np.loadtxt(lines[1:], delimiter=",")
    return {c: arr[:, i] for i, c in enumerate(cols)}


def load_truth(path):
    import tomllib

    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    return {k: v["value"] for k, v in doc["parameters"].items()}


# ------------------------------------------------------------------ body dynamics
def heli_body(tr, t, u1, y):
    """The engine as body-dynamics uses it: I, B and (ψ0, ψ'0) free, the rest known."""
    from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
    from heli_id.solvers.greybox.engine import fit_greybox
    from heli_id.models import ce150

    cfg = ce150.AZIMUTH_FIXED
    U = np.column_stack([u1, np.zeros_like(u1)])
    x0 = np.zeros(9)
    x0[0] = (y[0] - tr["y_elev0"]) / tr["k_elev"]
    x0[[4, 5, 8]] = u1[0]
    vals = dict(ce150.complete(tr), I_elev=tr["I_elev"] * 1.3, B_elev=tr["B_elev"] * 0.7)
    prob = GreyBoxProblem(ce150.ode(cfg), ce150.output(cfg, (0,)), ce150.PARAMS, vals,
                          ["I_elev", "B_elev"], ce150.UNITS,
                          [GreyBoxRecord(t, U, y[:, None], x0, [True, True] + [False] * 7)],
                          lower={"I_elev": 1e-7, "B_elev": 1e-8})
    g = fit_greybox(prob, shooting="auto")
    return g.result.ssr, g.result.values[:2]


def scipy_body(tr, t, u1, y):
    from scipy.integrate import solve_ivp
    from scipy.optimize import least_squares

    a1, b1, tg, T = tr["a1"], tr["b1"], tr["tau_g"], tr["T1"]
    k, y0 = tr["k_elev"], tr["y_elev0"]
    dt = t[1] - t[0]

    def rhs(tt, x, I, B):
        u = u1[min(int(tt / dt + 1e-9), u1.size - 1)]
        ud = x[3]
        tau = a1 * ud * abs(ud) + b1 * ud
        return [x[1], (tau - B * x[1] - tg * math.sin(x[0])) / I, (u - x[2]) / T,
                (x[2] - x[3]) / T]

    def res(th):
        I, B, p0, v0 = th[0] * 1e-3, th[1] * 1e-3, th[2], th[3]
        sol = solve_ivp(rhs, (t[0], t[-1]), [p0, v0, u1[0], u1[0]], t_eval=t, args=(I, B),
                        rtol=1e-9, atol=1e-11, max_step=dt)
        if sol.y.shape[1] != t.size:
            return np.full(t.size, 1e3)
        return k * sol.y[0] + y0 - y

    th0 = [tr["I_elev"] * 1.3e3, tr["B_elev"] * 0.7e3, (y[0] - y0) / k, 0.0]
    sol = least_squares(res, th0, method="trf", x_scale="jac", diff_step=1e-7,
                        ftol=1e-12, xtol=1e-12, gtol=1e-12)
    return float(sol.fun @ sol.fun), sol.x[:2] * 1e-3


def _rk4_step(ca, dt, a1, b1, tg, T1):
    """One RK4 step of the CE150 elevation (ψ, ψ', the motor's two lags) at the sample time,
    as both expert scripts write it: F(x, u, th), th = [I, B]·1e3."""
    x, u, th = ca.SX.sym("x", 4), ca.SX.sym("u"), ca.SX.sym("th", 2)
    m = x[3]
    acc = (a1 * m * ca.fabs(m) + b1 * m - th[1] * 1e-3 * x[1] - tg * ca.sin(x[0])) / \
        (th[0] * 1e-3)
    f = ca.Function("f", [x, u, th], [ca.vertcat(x[1], acc, (u - x[2]) / T1, (x[2] - x[3]) / T1)])
    k1 = f(x, u, th)
    k2 = f(x + dt / 2 * k1, u, th)
    k3 = f(x + dt / 2 * k2, u, th)
    k4 = f(x + dt * k3, u, th)
    return ca.Function("F", [x, u, th], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


def expert_body(tr, t, u1, y):
    import casadi as ca

    dt, N = float(t[1] - t[0]), t.size
    a1, b1, tg, T1, k, y0 = (tr[n] for n in ("a1", "b1", "tau_g", "T1", "k_elev", "y_elev0"))
    F = _rk4_step(ca, dt, a1, b1, tg, T1)
    TH, X = ca.MX.sym("TH", 2), ca.MX.sym("X", 4, N)
    g = ca.vec(X[:, 1:] - F.map(N - 1)(X[:, :-1], ca.DM(u1[:-1]).T, TH))
    r = k * X[0, :].T + y0 - ca.DM(y)
    w = ca.vertcat(TH, ca.vec(X))
    lf, lg, p = ca.MX.sym("lf"), ca.MX.sym("lg", g.shape[0]), ca.MX.sym("p", 0)
    Jr = ca.jacobian(r, w)
    hess = ca.Function("H", [w, p, lf, lg], [ca.triu(lf * ca.mtimes(Jr.T, Jr))],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    S = ca.nlpsol("S", "ipopt", {"x": w, "f": 0.5 * ca.sumsqr(r), "g": g},
                  {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                   "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-7, "hess_lag": hess})
    psi = (y - y0) / k
    X0 = np.vstack([psi, np.gradient(psi, dt), np.full(N, u1[0]), np.full(N, u1[0])])
    lbx = np.r_[1e-4, 1e-5, np.full(4 * N, -np.inf)]
    ubx = np.full(4 * N + 2, np.inf)
    lbx[4:6] = ubx[4:6] = u1[0]
    sol = S(x0=np.concatenate([[tr["I_elev"] * 1.3e3, tr["B_elev"] * 0.7e3],
                               X0.ravel(order="F")]), lbg=0, ubg=0, lbx=lbx, ubx=ubx)
    wv = np.array(sol["x"]).ravel()
    return 2 * float(sol["f"]), wv[:2] * 1e-3


def expert_lm_body(tr, t, u1, y):
    """What a CasADi user writes in 60 lines: RK4 at the sample time unrolled by mapaccum,
    the residual's exact Jacobian by CasADi's AD, a plain numpy Levenberg-Marquardt; unknowns
    I, B (×1e3) and ψ0, ψ'0, from the same start as the others."""
    import casadi as ca

    dt, N = float(t[1] - t[0]), t.size
    a1, b1, tg, T1, k, y0 = (tr[n] for n in ("a1", "b1", "tau_g", "T1", "k_elev", "y_elev0"))
    F = _rk4_step(ca, dt, a1, b1, tg, T1)
    p = ca.MX.sym("p", 4)                                    # I·1e3, B·1e3, ψ0, ψ'0
    X0 = ca.vertcat(p[2], p[3], u1[0], u1[0])
    X = F.mapaccum("sim", N - 1)(X0, ca.DM(u1[:-1]).T, ca.repmat(p[:2], 1, N - 1))
    psi = ca.horzcat(X0[0], X[0, :]).T
    r = k * psi + y0 - ca.DM(y)
    RJ = ca.Function("RJ", [p], [r, ca.jacobian(r, p)])
    pv = np.array([tr["I_elev"] * 1.3e3, tr["B_elev"] * 0.7e3, (y[0] - y0) / k, 0.0])
    rv, Jv = (np.array(v) for v in RJ(pv))
    rv = rv.ravel()
    lam = 1e-3
    for _ in range(100):
        g, H = Jv.T @ rv, Jv.T @ Jv
        step = np.linalg.solve(H + lam * np.diag(np.diag(H)), -g)
        rn, Jn = (np.array(v) for v in RJ(pv + step))
        rn = rn.ravel()
        if rn @ rn < rv @ rv:
            done = (rv @ rv - rn @ rn) <= 1e-12 * (rv @ rv)
            pv, rv, Jv, lam = pv + step, rn, Jn, lam / 3
            if done:
                break
        else:
            lam *= 4
    return float(rv @ rv), pv[:2] * 1e-3


# ------------------------------------------------------------------ the CTU grey-box log
LAAS_START = np.array([0, 0, 1.131, 0.0361, 0.0829, 0, -0.331, 0, 0], float)


def _laas_rhs(x, u, p):
    cl, bl, ae1, ae2, ce, be, at, ct, bt = p
    _, dtr, el, de, pi, dp = x
    Fs, Fd = u
    return np.array([dtr, -cl * dtr - bl * np.cos(el) * np.sin(pi) * Fs, de,
                     -ae1 * np.sin(el) - ae2 * np.sin(el) * np.cos(pi) - ce * de
                     + be * np.cos(pi) * Fs,
                     dp, -at * np.cos(el) * np.sin(pi) - ct * dp + bt * Fd])


def scipy_greybox(t, U, Y):
    from scipy.optimize import least_squares

    dt = t[1] - t[0]
    W = 1 / Y.std(axis=0)

    def res(p):
        x = np.zeros(6)
        X = np.empty((U.shape[0], 6))
        X[0] = x
        with np.errstate(all="ignore"):
            for k in range(U.shape[0] - 1):
                k1 = _laas_rhs(x, U[k], p)
                k2 = _laas_rhs(x + dt / 2 * k1, U[k], p)
                k3 = _laas_rhs(x + dt / 2 * k2, U[k], p)
                k4 = _laas_rhs(x + dt * k3, U[k], p)
                x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                X[k + 1] = x
        r = ((X[:, [0, 2, 4]] - Y) * W).ravel()
        return np.where(np.isfinite(r), r, 1e10)

    sol = least_squares(res, LAAS_START, method="trf")
    return float(sol.fun @ sol.fun), sol.x


HW_START = [10.17, 10.17, 1.0, 1.0, 1.0, 0.0, 0.1, 0.0, 1.084]


def scipy_hw(t, v, y):
    """The 8(+1)-parameter dead zone → tf(2, 1) → saturation model by least_squares."""
    from scipy.optimize import least_squares
    from scipy.signal import cont2discrete, lfilter

    dt = t[1] - t[0]

    def res(p):
        lo, up, sl, a1, a2, b0, b1, ylo, yhi = p
        w = np.where(v > up, v - up, 0.0) + sl * np.where(v < lo, v - lo, 0.0)
        num, den, _ = cont2discrete(([b0, b1], [1.0, a1, a2]), dt, method="zoh")
        with np.errstate(all="ignore"):
            z = lfilter(num.ravel(), den, w)
        r = np.minimum(np.maximum(z, ylo), yhi) - y
        return np.where(np.isfinite(r), r, 1e10)

    sol = least_squares(res, HW_START, method="trf")
    return float(sol.fun @ sol.fun), sol.x


def main(argv):
    case, path = argv[0], argv[1]
    t0 = time.perf_counter()
    if case == "scipy-hw":
        d = load_csv(path)
        cost, est = scipy_hw(d["t"], d["v_pitch"], d["pitch"])
    elif case == "scipy-greybox":
        d = load_csv(path)
        cost, est = scipy_greybox(d["t"], np.column_stack([d["Fs"], d["Fd"]]),
                                  np.column_stack([d["travel"], d["elev"], d["pitch"]]))
    else:
        d, tr = load_csv(path), load_truth(argv[2])
        fn = {"scipy-body": scipy_body, "expert-body": expert_body, "heli-body": heli_body,
              "expert-lm-body": expert_lm_body}[case]
        cost, est = fn(tr, d["t"], d["u1"], d["y_elev"])
    print(f"{time.perf_counter() - t0:.3f} s, cost {cost:.12g}, "
          + " ".join(f"{v:.8g}" for v in est))


if __name__ == "__main__":
    main(sys.argv[1:])
