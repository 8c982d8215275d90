"""Performance against baselines, measured in one process on the same data (quality.md).

    python benchmarks/run.py [--quick] [CASE ...]

Cases: body40 (nonlinear body-dynamics fit, 40 s at 100 Hz) and stair600 (the same model
on a 600 s staircase, 60 000 samples), each against scipy ``least_squares`` over ``solve_ivp``
single shooting; arx1m (ARX on 1 000 000 samples against a bare ``numpy.linalg.lstsq`` on the
same regressor); batch (a whole bundled lab's batch, reports included); help
(``heli-id --help``). Prints a table: case, heli-id time, baseline time, ratio, and the
relative cost difference where both minimise the same cost.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _truth():
    from heli_id.virtual import ce150 as v

    return v.draw_truth(1)


def _release_record(duration):
    from heli_id.virtual import ce150 as v

    tr = _truth()
    rng = np.random.default_rng(3)
    u = 0.35
    rec = v._release(tr, rng, "elev", u, 0.25, duration, tr["B_elev"])
    return tr, rec["t"], rec["u1"], rec["y_elev"]


def _stair_record():
    """A 600 s staircase of u1 (azimuth fixed) that starts settled at its first level."""
    from heli_id.models import ce150
    from heli_id.virtual import ce150 as v

    tr = _truth()
    rng = np.random.default_rng(4)
    levels = [0.3, 0.35, 0.4, 0.32, 0.25, 0.3, 0.38, 0.42, 0.36, 0.3] * 2
    t, u = v.staircase(levels, 30.0)
    eq = ce150.equilibrium(tr, u1=levels[0], config=ce150.AZIMUTH_FIXED)
    _, Y = ce150.simulate(tr, t, np.column_stack([u, 0 * u]), x0=eq["x"],
                          config=ce150.AZIMUTH_FIXED)
    return tr, t, u, v.Sensor(rng, tr["k_elev"])(Y[:, 0])


def heli_fit(tr, t, u1, y):
    """The engine as body-dynamics uses it: I, B and (ψ0, ψ'0) free, the rest known."""
    from heli_id.fitting.greybox import GreyBoxProblem, GreyBoxRecord, fit_greybox
    from heli_id.models import ce150

    cfg = ce150.AZIMUTH_FIXED
    U = np.column_stack([u1, np.zeros_like(u1)])
    x0 = np.zeros(9)
    x0[0] = (y[0] - tr["y_elev0"]) / tr["k_elev"]
    x0[[4, 5, 8]] = u1[0]
    vals = dict(tr, I_elev=tr["I_elev"] * 1.3, B_elev=tr["B_elev"] * 0.7)
    prob = GreyBoxProblem(ce150.ode(cfg), ce150.output(cfg, (0,)), ce150.PARAMS, vals,
                          ["I_elev", "B_elev"], ce150.UNITS,
                          [GreyBoxRecord(t, U, y[:, None], x0, [True, True] + [False] * 7)],
                          lower={"I_elev": 1e-7, "B_elev": 1e-8})
    g = fit_greybox(prob, shooting="auto")
    return g.result.ssr, g.result.values[:2]


def scipy_fit(tr, t, u1, y):
    """Baseline: least_squares (TRF, finite differences) over solve_ivp single shooting, the
    same equations and the same held input, parameters (I, B, ψ0, ψ'0)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import least_squares

    a1, b1, tg, T = tr["a1"], tr["b1"], tr["tau_g"], tr["T1"]
    k, y0 = tr["k_elev"], tr["y_elev0"]
    dt = t[1] - t[0]

    def rhs(tt, x, I, B):
        i = min(int(tt / dt + 1e-9), u1.size - 1)
        u = u1[i]
        ud = x[3]
        tau = a1 * ud * abs(ud) + b1 * ud
        return [x[1], (tau - B * x[1] - tg * math.sin(x[0])) / I, (u - x[2]) / T, (x[2] - x[3]) / T]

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
    r = sol.fun
    return float(r @ r), sol.x[:2] * 1e-3


def timed(fn, *a):
    t0 = time.perf_counter()
    if fn is subprocess.run:
        out = fn(a[0], capture_output=True)
    else:
        out = fn(*a)
    return time.perf_counter() - t0, out


def case_fit(name, data):
    tr, t, u1, y = data
    th, (ch, vh) = timed(heli_fit, tr, t, u1, y)
    tb, (cb, vb) = timed(scipy_fit, tr, t, u1, y)
    return (name, f"{t.size} samples", th, tb, tb / th, abs(ch - cb) / cb,
            f"I {vh[0]:.6g} vs {vb[0]:.6g}")


def case_arx():
    from heli_id.fitting.arx import arx_regressor, fit_arx_ls

    rng = np.random.default_rng(0)
    n = 1_000_000
    u = rng.standard_normal(n)
    e = 0.01 * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):   # y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 0.5 u(k-1) + e
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + e[k]
    # warm (first-touch allocation, imports), then the best of three for both
    fit_arx_ls(y, u[:, None], 2, [2], [1])
    th = min(timed(fit_arx_ls, y, u[:, None], 2, [2], [1])[0] for _ in range(3))
    Phi, Y = arx_regressor(y, u[:, None], 2, [2], [1])
    np.linalg.lstsq(Phi, Y, None)
    tb = min(timed(np.linalg.lstsq, Phi, Y, None)[0] for _ in range(3))
    return ("arx1m", f"{n} samples", th, tb, tb / th, float("nan"), "na=2 nb=2 nk=1")


def case_batch(jobs):
    out = tempfile.mkdtemp()
    cmd = [sys.executable, "-m", "heli_id", "batch", *sorted(
        os.path.join(ROOT, "experiments", f) for f in os.listdir(os.path.join(ROOT, "experiments"))
        if f.endswith(".toml")), "--out", out, "--jobs", str(jobs), "--force"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return (f"batch (jobs={jobs})", "experiments/*.toml", time.perf_counter() - t0,
            float("nan"), float("nan"), float("nan"), out)


def case_help():
    best = min(timed(subprocess.run, [sys.executable, "-m", "heli_id", "--help"],
                     True)[0]
               for _ in range(5))
    return ("heli-id --help", "", best, float("nan"), float("nan"), float("nan"), "goal < 0.5 s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=["body40", "stair600", "arx1m", "batch", "help"])
    ap.add_argument("--quick", action="store_true", help="skip the 600 s baseline")
    args = ap.parse_args()
    rows = []
    for c in args.cases:
        if c == "body40":
            rows.append(case_fit("body-dynamics 40 s", _release_record(40.0)))
        elif c == "stair600" and not args.quick:
            rows.append(case_fit("staircase 600 s", _stair_record()))
        elif c == "arx1m":
            rows.append(case_arx())
        elif c == "batch":
            rows.append(case_batch(1))
            rows.append(case_batch(2))
        elif c == "help":
            rows.append(case_help())
    print("| case | data | heli-id [s] | baseline [s] | ratio | cost rel. diff | note |")
    print("|---|---|---|---|---|---|---|")
    for name, data, th, tb, ratio, dc, note in rows:
        f = lambda v, p=3: "" if v != v else f"{v:.{p}g}"
        print(f"| {name} | {data} | {f(th)} | {f(tb)} | {f(ratio)} | {f(dc, 2)} | {note} |")


if __name__ == "__main__":
    main()
