"""Covariances decided on column-equilibrated Jacobians (scales 1, 1e8, 1e-4 as identifiable as
three of scale 1), and the Newey-West sandwich for autocorrelated residuals: its agreement with
the textbook formula, its rank handling, and the coverage of its intervals."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.solvers.result import build_result, covariance_from_jacobian, solve_scaled
from heli_id.solvers.uncertainty import (correlation_length, hac_covariance, hac_lag,
                                         robust_covariance)

SCALES = np.array([1.0, 1e8, 1e-4])


def _well_scaled(n=20000, seed=4):
    rng = np.random.default_rng(seed)
    J0 = rng.normal(size=(n, 3))
    J0[:, 2] += 0.5 * J0[:, 0]                 # correlated, but plainly identifiable
    return J0, 0.1 * rng.normal(size=n)


def test_rank_is_decided_on_the_scaled_columns():
    """Columns of scales 1, 1e8, 1e-4: every parameter identifiable, errors finite and equal
    to the well-scaled problem's mapped back (raw-J rank called the third one null: ∞)."""
    J0, r = _well_scaled()
    n = J0.shape[0]
    ref = covariance_from_jacobian(J0, r @ r, n - 3)
    cov = covariance_from_jacobian(J0 * SCALES, r @ r, n - 3)
    assert np.all(np.isfinite(cov))
    np.testing.assert_allclose(cov, ref / np.outer(SCALES, SCALES), rtol=1e-8)
    f = build_result(["a", "b", "c"], ["1"] * 3, [1.0, 1e-8, 1e4], r, J0 * SCALES, method="t")
    np.testing.assert_allclose(f.stderr * SCALES, np.sqrt(np.diag(ref)), rtol=1e-8)
    # a column the data do not see is still infinite, the others not
    dead = covariance_from_jacobian(np.column_stack([J0 * SCALES, np.zeros(n)]), r @ r, n - 4)
    assert np.isinf(dead[3, 3]) and np.all(np.isfinite(np.diag(dead)[:3]))


def test_hac_on_scaled_columns_matches_the_well_scaled_reference():
    """The Newey-West sandwich from the scaled SVD: the textbook (XᵀX)⁻¹S(XᵀX)⁻¹ on a
    well-scaled X, and the same mapped back on columns 1, 1e8, 1e-4 (inv(XᵀX) there fails)."""
    rng = np.random.default_rng(5)
    X = rng.normal(size=(3000, 3))
    e = np.convolve(rng.normal(size=3020), np.ones(20) / 20, "valid")[:3000]
    G = X * e[:, None]
    S = G.T @ G
    for k in range(1, 31):
        Gk = G[k:].T @ G[:-k]
        S += (1 - k / 31) * (Gk + Gk.T)
    Xi = np.linalg.inv(X.T @ X)
    ref = Xi @ S @ Xi
    np.testing.assert_allclose(hac_covariance(X, e, 30), ref, rtol=1e-10)
    scaled = hac_covariance(X * SCALES, e, 30)
    assert np.all(np.isfinite(scaled))
    np.testing.assert_allclose(scaled, ref / np.outer(SCALES, SCALES), rtol=1e-7)
    rob = robust_covariance(X * SCALES, e, 30)          # with n/dof
    np.testing.assert_allclose(rob, scaled * 3000 / 2997, rtol=1e-10)


def test_least_squares_solve_without_normal_equations():
    """Nearly collinear columns (scaled condition ~1e6) of scales 1, 1e8, 1e-4: the scaled SVD
    returns the exact solution to 1e-8, where the normal equations (condition squared, 1e12
    after scaling, 1e36 before) lose it."""
    rng = np.random.default_rng(6)
    x = rng.normal(size=(500, 1))
    J0 = np.column_stack([x, x + 1e-6 * rng.normal(size=(500, 1)), rng.normal(size=(500, 1))])
    truth = np.array([[1.0, -2.0], [0.5, 3.0], [2.0, 1.0]])
    B = J0 @ truth
    np.testing.assert_allclose(solve_scaled(J0 * SCALES, B) * SCALES[:, None], truth,
                               rtol=1e-8)
    from heli_id.kinds.arx.estimator import fit_arx_ls

    u = J0[:, :2] * SCALES[1:]
    f = fit_arx_ls(J0[:, :2] @ [1.0, 0.5], u, 0, [1, 1], [0, 0])
    np.testing.assert_allclose(f.values * SCALES[1:], [1.0, 0.5], rtol=1e-8)
    assert np.all(np.isfinite(f.stderr))


def test_correlation_length_and_lag():
    rng = np.random.default_rng(7)
    white = rng.normal(size=4000)
    assert correlation_length(white) <= 2
    ar = np.zeros(4000)
    for k in range(1, 4000):
        ar[k] = 0.9 * ar[k - 1] + white[k]
    ell = correlation_length(ar)
    assert 20 <= ell <= 60, ell                 # 0.9^k within 2.58/√4000 at k ≈ 36
    assert hac_lag(ar) == 3 * ell
    # two records: the lag never exceeds a quarter of the shortest; interleaved outputs
    assert hac_lag(ar, segments=[3900, 100]) == 25
    both = np.column_stack([white, ar]).ravel()
    assert correlation_length(both, rows_per_step=2) == ell
    with pytest.raises(ValueError, match="do not add up"):
        robust_covariance(np.ones((4000, 1)), ar, segments=[100])


def _ar1(rng, n, phi):
    e = np.empty(n)
    w = rng.normal(size=n)
    e[0] = w[0] / np.sqrt(1 - phi ** 2)
    for k in range(1, n):
        e[k] = phi * e[k - 1] + w[k]
    return e


def _regression_coverage(draws: int, n: int = 800, phi: float = 0.8):
    """y = a·x + b·z + e, x an AR(1) regressor, e an AR(1) disturbance (both coloured)."""
    rng = np.random.default_rng(11)
    hit_white = hit_hac = 0
    for _ in range(draws):
        x, e = _ar1(rng, n, phi), _ar1(rng, n, phi)
        X = np.column_stack([x, np.ones(n)])
        y = X @ [2.0, 1.0] + e
        theta = np.linalg.lstsq(X, y, rcond=None)[0]
        r = y - X @ theta
        se_w = np.sqrt(covariance_from_jacobian(X, r @ r, n - 2)[0, 0])
        se_h = np.sqrt(robust_covariance(X, r, fixed_b=True)[0, 0])
        hit_white += abs(theta[0] - 2.0) < 1.96 * se_w
        hit_hac += abs(theta[0] - 2.0) < 1.96 * se_h
    return hit_white / draws, hit_hac / draws


def test_hac_coverage_light():
    white, hac = _regression_coverage(200)
    assert white < 0.8                          # white-noise errors: overconfident
    assert 0.88 <= hac <= 0.99, hac


@pytest.mark.slow
def test_hac_coverage_full():
    white, hac = _regression_coverage(2000)
    assert 0.90 <= hac <= 0.98, hac


def test_published_robust_errors_are_never_below_the_white_noise_ones():
    """An initial state is seen in the first samples only, where the residuals are small
    because it fits them: a sandwich alone gives it an error 1e7 times too small (tf on the
    2-DOF pitch log: 1.8e-09 against 0.053). The published errors keep the robust ones where
    larger and the white-noise ones as a floor; the covariance stays a covariance."""
    from heli_id.solvers.uncertainty import coloured_residual_errors, no_smaller_than

    rng = np.random.default_rng(12)
    n = 2000
    t = np.arange(n) * 0.01
    x = _ar1(rng, n, 0.95)
    J = np.column_stack([x, np.exp(-t / 0.02)])           # the second: a fast free response
    e = 0.1 * _ar1(rng, n, 0.9)
    theta = np.linalg.lstsq(J, e, rcond=None)[0]
    r = e - J @ theta
    f = build_result(["k", "x0"], ["1", "1"], theta, r, J, method="t")
    rob, kind = coloured_residual_errors(f, white=False)
    raw = np.sqrt(np.diag(robust_covariance(J, r)))
    assert raw[1] < 0.5 * f.stderr[1]                    # the sandwich's blind spot
    assert rob.stderr[1] == pytest.approx(f.stderr[1], rel=1e-12)
    assert rob.stderr[0] >= raw[0] and rob.stderr[0] > 2 * f.stderr[0]
    assert np.all(np.linalg.eigvalsh(rob.covariance) > 0)
    assert kind["stderr_white"] == {"k": f.stderr[0], "x0": f.stderr[1]}
    for v in (0.0, -1e-20):                 # none left, or a rounding error below zero
        c = no_smaller_than(np.array([[4.0, 1e-12], [1e-12, v]]), np.eye(2))
        np.testing.assert_allclose(c, [[4.0, 0.0], [0.0, 1.0]])


def test_residuals_correlated_over_much_of_the_record_are_a_caveat():
    """Where three correlation lengths exceed a quarter of the record the Newey-West lag is
    cut short and the published errors may still be too small: said, not hidden. Here an
    AR(1) disturbance of φ = 0.98 over 300 samples: the 95 % intervals cover well below 95 %
    (the caveat is earned), while φ = 0.8 over 800 samples carries none."""
    from heli_id.solvers.uncertainty import coloured_residual_errors

    rng = np.random.default_rng(5)

    def fitted(n, phi):
        x, e = _ar1(rng, n, phi), _ar1(rng, n, phi)
        X = np.column_stack([x, np.ones(n)])
        theta = np.linalg.lstsq(X, X @ [2.0, 1.0] + e, rcond=None)[0]
        r = X @ [2.0, 1.0] + e - X @ theta
        f, kind = coloured_residual_errors(build_result(["a", "b"], ["1", "1"], theta, r, X,
                                                        method="t"), white=False)
        return abs(theta[0] - 2.0) < 1.96 * f.stderr[0], kind

    short = [fitted(300, 0.98) for _ in range(150)]
    said = [k["stderr_caveat"] for _, k in short if "stderr_caveat" in k]
    assert len(said) > 0.6 * len(short)         # the sample correlation length is short-biased
    assert "% of the record" in said[0]
    assert np.mean([hit for hit, _ in short]) < 0.9
    assert not any("stderr_caveat" in fitted(800, 0.8)[1] for _ in range(20))
