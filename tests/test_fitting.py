"""The fitting core beyond NIST: linear LS statistics, identifiability, multi-start, the
steady-state detector and the residual tests."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.solvers import (deterministic_starts, find_steady_levels, linear_lsq,
                             nonlinear_lsq)
from heli_id.solvers.residuals import autocorrelation_test, cross_correlation_test
from heli_id.solvers.metrics import fit_percent


def test_linear_lsq_matches_closed_form_and_covers_truth():
    rng = np.random.default_rng(3)
    x = np.linspace(-1, 1, 40)
    X = np.column_stack([x, np.ones_like(x)])
    hits = 0
    for _ in range(400):
        y = 2.0 * x + 0.5 + 0.1 * rng.standard_normal(x.size)
        f = linear_lsq(X, y, ["k", "y0"], ["MU/rad", "MU"])
        hits += abs(f["k"] - 2.0) < 1.96 * f.se("k")
    # closed form for the last draw
    s2 = f.ssr / (x.size - 2)
    cov = s2 * np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(f.covariance, cov, rtol=1e-10, atol=1e-15)
    assert f.dof == 38 and f.aic < f.bic + 10
    assert 0.92 <= hits / 400 <= 0.98


def test_collinear_parameters_are_named():
    x = np.linspace(0, 1, 20)
    X = np.column_stack([x, 2 * x])           # only k1 + 2·k2 is seen
    f = linear_lsq(X, 3 * x, ["k1", "k2"], ["1", "1"])
    assert not f.identifiability.identifiable
    assert "k1, k2 are not separable" in " ".join(f.identifiability.warnings)
    assert np.isinf(f.stderr).all()


def test_nonlinear_multistart_escapes_a_plateau():
    x = np.linspace(0.1, 5, 30)
    y = 3.0 * np.exp(-0.8 * x)
    # from b = 600 the exponential is dead on the data: a plateau with a rank-deficient Jacobian
    f = nonlinear_lsq(lambda b: y - b[0] * np.exp(-b[1] * x), [1.0, 600.0], ["a", "b"], ["1", "1"])
    assert f.starts_tried > 1
    np.testing.assert_allclose(f.values, [3.0, 0.8], rtol=1e-8)


def test_deterministic_starts_are_deterministic_and_bounded():
    a = deterministic_starts([1.0, -2.0], 5, lower=[0.5, -10], upper=[3.0, 0])
    b = deterministic_starts([1.0, -2.0], 5, lower=[0.5, -10], upper=[3.0, 0])
    assert all(np.array_equal(p, q) for p, q in zip(a, b))
    assert all(0.5 <= p[0] <= 3 and -10 <= p[1] <= 0 for p in a)


def _pendulum_staircase(levels, hold=20.0, dt=0.01, zeta=0.15, wn=3.0, noise=1e-3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0, hold * len(levels), dt)
    u = np.repeat(levels, int(round(hold / dt)))[: t.size]
    y = np.zeros_like(t)
    x, v = 0.0, 0.0
    for i in range(1, t.size):   # semi-implicit Euler on x'' = wn²(u − x) − 2ζ wn x'
        v += dt * (wn ** 2 * (u[i] - x) - 2 * zeta * wn * v)
        x += dt * v
        y[i] = x
    q = 5e-4
    return t, u, np.round((y + noise * rng.standard_normal(t.size)) / q) * q


def test_steady_levels_found_and_counted():
    levels = [0.0, 0.2, 0.5, 0.3, -0.1]
    t, u, y = _pendulum_staircase(levels)
    found = find_steady_levels(t, u, y)
    assert [round(f.u, 6) for f in found] == levels
    assert found[0].n_used == found[0].n_total     # starts at rest: all of it settled
    for f in found[1:]:
        assert f.settled and 100 < f.n_used < f.n_total
        assert abs(f.y - f.u) < 3e-4
    # a level too short to settle is flagged, not averaged
    t, u, y = _pendulum_staircase([0.0, 1.0], hold=4.0, zeta=0.01)
    last = find_steady_levels(t, u, y)[-1]
    assert not last.settled and "did not settle" in last.reason


def test_residual_tests():
    rng = np.random.default_rng(1)
    e = rng.standard_normal(2000)
    assert autocorrelation_test(e)["white"]
    ar = np.convolve(e, [1, 0.9, 0.8], mode="same")
    assert not autocorrelation_test(ar)["white"]
    u = rng.standard_normal(2000)
    assert cross_correlation_test(u, e)["independent"]
    assert not cross_correlation_test(u, e + 0.5 * np.roll(u, 3))["independent"]
    assert fit_percent(np.array([1.0, 2, 3]), np.array([1.0, 2, 3])) == 100.0


def test_profiles_show_what_is_determined():
    from heli_id.solvers.profiles import profile

    rng = np.random.default_rng(4)
    x = np.linspace(0.1, 5, 40)
    y = 3.0 * np.exp(-0.8 * x) + 0.01 * rng.standard_normal(x.size)
    fun = lambda b: y - b[0] * np.exp(-b[1] * x)
    f = nonlinear_lsq(fun, [2.0, 1.0], ["a", "b"], ["1", "1"])
    curves = profile(fun, f)
    for name in ("a", "b"):
        g, d = curves.curves[name]
        assert min(d) > -1e-6 and d[len(d) // 2] == pytest.approx(0, abs=1e-6)
        # a profile likelihood reaches about 1 at ±1 se, 9 at ±3 se for a well-determined parameter
        assert d[0] == pytest.approx(9, rel=0.3) and d[-1] == pytest.approx(9, rel=0.3)


def test_cluster_covariance():
    """White residuals: the sandwich agrees with s²·(JᵀJ)⁻¹ (over many clusters, columns
    scaled 1e11 apart); residuals correlated within clusters: it is larger, by about the
    cluster's effective size; a column the data do not see: infinite; sizes that do not add
    up: refused."""
    from heli_id.solvers.result import covariance_from_jacobian
    from heli_id.solvers.uncertainty import cluster_covariance

    rng = np.random.default_rng(3)
    n, m = 20000, 50
    J = rng.normal(size=(n, 3)) * np.array([1.0, 1e8, 1e-3])
    r = 0.1 * rng.normal(size=n)
    white = np.sqrt(np.diag(covariance_from_jacobian(J, r @ r, n - 3)))
    robust = np.sqrt(np.diag(cluster_covariance(J, r, [m] * (n // m))))
    np.testing.assert_allclose(robust / white, 1.0, atol=0.12)
    # a shared shock per cluster, in both the residual and the regressor: about √m wider
    shock = np.repeat(rng.normal(size=n // m), m)
    Jc = np.column_stack([J[:, 0] + shock, J[:, 1]])
    rc = 0.1 * (rng.normal(size=n) + shock)
    ratio = np.sqrt(np.diag(cluster_covariance(Jc, rc, [m] * (n // m))))[0] / \
        np.sqrt(covariance_from_jacobian(Jc, rc @ rc, n - 2)[0, 0])
    assert 3 < ratio < 10, ratio
    dead = cluster_covariance(np.column_stack([J, np.zeros(n)]), r, [m] * (n // m))
    assert np.isinf(dead[3, 3]) and np.all(np.isfinite(np.diag(dead)[:3]))
    with pytest.raises(ValueError, match="do not add up"):
        cluster_covariance(J, r, [m] * 3)
