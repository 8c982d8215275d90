"""The grey-box engine's own solvers tested directly, not through a fit command:

- :func:`heli_id.solvers.lm.levenberg_marquardt` (single shooting's LM) and
  :func:`heli_id.solvers.greybox.shooting.constrained_gauss_newton` (multiple shooting's
  Gauss–Newton/KKT iteration) on NIST's certified nonlinear regression problems (StRD), from
  both certified starts, against the certified estimates, standard deviations and residual
  sum of squares; the constrained solver on a *lifted* form of each problem (the data split
  in two, each half with its own copy of the parameters, the copies tied by equality
  constraints: what multiple shooting does with its nodes);
- the whole engine, single and multiple shooting, against scipy's ``least_squares`` on a
  small ODE fit with the same discretisation (and the truth within a few standard errors).

Jacobians of the NIST models by complex step (exact to rounding for these analytic models).
"""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.solvers.lm import levenberg_marquardt
from heli_id.solvers.result import build_result
from heli_id.solvers.greybox.shooting import Linearization, constrained_gauss_newton

from test_nist_strd import HIGHER_REACHED, MODELS, STDERR_DIGITS, TRANSFORM, digits, load, rel


def problem(name):
    level, starts, cert, sd, rss, x, y = load(name)
    if name in TRANSFORM:
        y = TRANSFORM[name](y)
    f = MODELS[name]

    def r(b):
        return f(b, x) - y

    def rj(b):
        b = np.asarray(b, float)
        h = 1e-30 * np.maximum(np.abs(b), 1.0)
        J = np.empty((y.size, b.size))
        for i in range(b.size):
            bc = b.astype(complex)
            bc[i] += 1j * h[i]
            J[:, i] = f(bc, x).imag / h[i]
        return r(b), J

    return level, starts, cert, sd, rss, r, rj


# Problems LM does not reach to 6 digits from the given start (known limits, reported as
# skips by the test): the far starts of the hardest higher-difficulty problems.
LM_LIMITS = {("BoxBOD", 0), ("MGH10", 0), ("MGH17", 0)}
# The constrained solver stops at a relative cost change of 1e-10 (in the engine single
# shooting polishes after it): on these its estimates agree to 4-5 digits only, or (Nelson's
# and MGH17's far starts) it ends elsewhere.
GN_LIMITS = {("ENSO", 0), ("ENSO", 1), ("Gauss3", 1), ("MGH17", 0), ("Nelson", 0)}
NAMES = sorted(MODELS)
INF = np.full(1, np.inf)


def check(name, b, rj, cert, sd, rss):
    r, J = rj(b)
    res = build_result([f"b{i}" for i in range(b.size)], [""] * b.size, b, r, J, method="t")
    assert digits(res.values, cert) >= 6, (name, res.values, cert)
    assert digits(res.stderr, sd) >= STDERR_DIGITS.get(name, 6), (name, res.stderr, sd)
    assert rel(res.ssr, rss) < (1e-2 if name in STDERR_DIGITS else 1e-6)


@pytest.mark.parametrize("which", [0, 1], ids=["start1", "start2"])
@pytest.mark.parametrize("name", NAMES)
def test_levenberg_marquardt_on_nist(name, which):
    level, starts, cert, sd, rss, r, rj = problem(name)
    if (level == "Higher" and name not in HIGHER_REACHED) or (name, which) in LM_LIMITS:
        pytest.skip(f"{name} not reached by LM from start {which + 1}")
    n = cert.size
    out = levenberg_marquardt(rj, r, starts[:, which], np.full(n, -np.inf), np.full(n, np.inf),
                              max_iter=1000, ftol=1e-15)
    assert out.status in ("converged", "stalled"), out.status   # stalled: at round-off
    check(name, out.x, rj, cert, sd, rss)


def lifted(rj, n, m):
    """v = [b (n), b' (n)]: the first m observations see b, the rest b'; d = b − b'."""
    import scipy.sparse as sp

    C = sp.csc_matrix(np.hstack([np.eye(n), -np.eye(n)]))

    def split(v):
        (ra, Ja), (rb, Jb) = rj(v[:n]), rj(v[n:])
        r = np.r_[ra[:m], rb[m:]]
        J = np.zeros((r.size, 2 * n))
        J[:m, :n], J[m:, n:] = Ja[:m], Jb[m:]
        return r, J

    def linearize(v):
        r, J = split(v)
        return Linearization(0.5 * float(r @ r), sp.csc_matrix(J), r, v[:n] - v[n:], C)

    def merit(v):
        r, _ = split(v)
        return 0.5 * float(r @ r), v[:n] - v[n:]

    return linearize, merit


@pytest.mark.parametrize("which", [0, 1], ids=["start1", "start2"])
@pytest.mark.parametrize("name", NAMES)
def test_constrained_gauss_newton_on_lifted_nist(name, which):
    """The copies start apart (b' = 1.01·b on the second copy): the constraints must pull
    them together while the cost is minimised."""
    level, starts, cert, sd, rss, r, rj = problem(name)
    if level == "Higher" or (name, which) in GN_LIMITS:
        pytest.skip(f"{name} not reached by the constrained Gauss–Newton from start {which + 1}")
    n, b0 = cert.size, starts[:, which]
    m = r(b0).size // 2
    linearize, merit = lifted(rj, n, m)
    v, status, it = constrained_gauss_newton(linearize, merit, np.r_[b0, 1.01 * b0],
                                             np.full(2 * n, -np.inf), np.full(2 * n, np.inf),
                                             max_iter=500)
    assert status == "converged", (status, it)
    assert np.max(np.abs(v[:n] - v[n:]) / np.abs(v[:n])) < 1e-9
    check(name, v[:n], rj, cert, sd, rss)


# ------------------------------------------------------------------ a small ODE fit
TRUTH = {"a": 4.0, "b": 0.6, "c": 2.0}


def oscillator_problem(seed=3, sigma=0.01):
    """ẍ = −a·x − b·ẋ + c·u, the position measured with white noise σ; a PRBS-like input."""
    import casadi as ca

    from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
    from heli_id.models.integrate import rk4

    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 3)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], -p[0] * x[0] - p[1] * x[1] + p[2] * u[0])])
    h = ca.Function("h", [x, u, p], [x[0]])
    dt, N = 0.02, 600
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.choice([-1.0, 1.0], N // 25), 25)[:, None]
    F = rk4(f, 2, 1, 3, dt, 1)
    X = np.zeros((N, 2))
    pt = np.array([TRUTH[k] for k in "abc"])
    for k in range(N - 1):
        X[k + 1] = np.array(F(X[k], U[k], pt)).ravel()
    y = X[:, :1] + sigma * rng.normal(size=(N, 1))
    rec = GreyBoxRecord(np.arange(N) * dt, U, y, np.zeros(2), [False, False], "osc")
    return GreyBoxProblem(f, h, ["a", "b", "c"], {"a": 1.0, "b": 2.0, "c": 0.5}, ["a", "b", "c"],
                          {}, [rec], lower={"a": 0.0, "b": 0.0})


@pytest.mark.parametrize("shooting", ["single", "multiple"])
def test_engine_against_scipy_least_squares(shooting):
    """The engine's LM (and its multiple shooting) and scipy's trf on the very same residuals
    (the engine's RK4 simulation) reach the same optimum; the truth within 4 standard errors
    and 5 %."""
    from scipy.optimize import least_squares

    from heli_id.solvers.greybox.engine import Engine, fit_greybox

    prob = oscillator_problem()
    g = fit_greybox(prob, shooting=shooting, restarts=0)
    eng = Engine(prob, 200)
    ref = least_squares(eng.residual, eng.start, jac=lambda w: eng.residual_jacobian(w)[1],
                        bounds=(eng.lower, eng.upper), method="trf", x_scale="jac",
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert ref.success
    r = g.result
    np.testing.assert_allclose(r.values, ref.x, rtol=1e-6)
    for i, k in enumerate("abc"):
        assert abs(r.values[i] - TRUTH[k]) < 4 * r.stderr[i], (k, r.values[i], r.stderr[i])
        assert abs(r.values[i] - TRUTH[k]) < 0.05 * TRUTH[k]
    if shooting == "multiple":
        assert g.lift_info["intervals"][0] > 1
