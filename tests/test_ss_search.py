"""The pieces that make ``fit ss`` fast: the solver core's bounds (an optimum on a bound is
reached, not approached by halves), the sensitivities as one recursion, the matrix logarithm
without scipy, the integrator snapped where a mode creeps to the origin, and a long record's
search on its first samples."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.kinds.ss import zoh
from heli_id.solvers.matfun import logm
from heli_id.kinds.ss.fit import fit_ss
from heli_id.solvers import recursion
from heli_id.solvers.lm import levenberg_marquardt
from test_ss_structure import assert_poles_hold, steps_record


def test_an_optimum_on_a_bound_is_reached_in_a_few_steps():
    """min (x₀ + 1)² + (x₁ − 2)² over x₀ ≥ 0: the step presses x₀ against 0 every time;
    halving towards the bound would take some forty steps to 1e-12, landing the second time
    takes a few. The unconstrained variable reaches its optimum too."""
    def rr(x):
        return np.array([x[0] + 1.0, x[1] - 2.0])

    def rj(x):
        return rr(x), np.eye(2)
    out = levenberg_marquardt(rj, rr, np.array([3.0, 0.0]), np.array([0.0, -np.inf]),
                              np.array([np.inf, np.inf]), max_iter=200, land=True)
    assert out.status == "converged" and out.iterations <= 6
    assert out.x[0] == 0.0 and out.x[1] == pytest.approx(2.0, abs=1e-5)


def test_a_wild_first_step_does_not_pin_a_variable_to_its_bound():
    """A first step that overshoots the bound only once (the optimum is inside) leaves the
    variable free: it ends at the interior optimum."""
    def rr(x):
        return np.array([10.0 * (x[0] - 0.5), x[0] * x[1] - 1.0])

    def rj(x):
        return rr(x), np.array([[10.0, 0.0], [x[1], x[0]]])
    out = levenberg_marquardt(rj, rr, np.array([4.0, 1.0]), np.array([0.0, -np.inf]),
                              np.array([np.inf, np.inf]), max_iter=200, mu0=1e-9,
                              land=True)
    assert out.status == "converged"
    assert out.x == pytest.approx([0.5, 2.0], abs=1e-8)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_sensitivities_recursion_equals_one_column_at_a_time(compiled, monkeypatch):
    rng = np.random.default_rng(5)
    n, N, K = 700, 4, 9
    Phi = 0.3 * rng.standard_normal((N, N))
    Phi[1, 2] = 0.0                                 # the loop skips Φ's zeros
    W = rng.standard_normal((n, N, K))
    z0 = rng.standard_normal((N, K))
    if not compiled:
        monkeypatch.setattr(recursion, "_compiled", lambda kind="held": None)
    Z = recursion.state_recursion_cols(Phi, W, z0)
    for j in range(K):
        z, ref = z0[:, j], np.empty((n, N))
        for k in range(n):
            z = Phi @ z + W[k, :, j]
            ref[k] = z
        assert np.allclose(Z[:, :, j], ref, rtol=1e-12, atol=1e-12)


def test_the_matrix_logarithm_is_scipys():
    """On ZOH matrices [[A_d, B_d], [0, I]] of random stable plants, integrators (a Jordan
    block at 1) included, and on one with a negative real eigenvalue (scipy's then)."""
    from scipy.linalg import logm as scipy_logm

    rng = np.random.default_rng(2)
    for t in range(60):
        n = int(rng.integers(1, 7))
        A = rng.standard_normal((n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.01, 2)) * np.eye(n)
        if t % 3 == 0:
            A[0, :] = 0.0
        Ad, Bd = zoh(A, rng.standard_normal((n, 2)), float(rng.choice([0.002, 0.01, 0.5])))
        M = np.eye(n + 2)
        M[:n, :n], M[:n, n:] = Ad, Bd
        ref = np.real(scipy_logm(M))
        assert np.allclose(logm(M), ref, rtol=1e-10, atol=1e-10 * max(1, np.abs(ref).max()))
    M = np.diag([-0.5, 0.9])
    assert np.allclose(np.real(logm(M)), np.real(scipy_logm(M)))


def test_a_long_record_is_searched_on_its_head_and_polished_on_all_of_it():
    """40 000 samples (over the 30 000 from which the order and structure are chosen on the
    first 10 000) of a coupled 2 × 2 plant, every input driving every mode: the model comes
    back coupled, converged on the whole record, its poles within 3 standard errors and
    1 % of the truth."""
    A = np.array([[0.0, 1.0, 0, 0], [-2.25, -0.9, 0, 0], [0, 0, -0.8, 0], [0, 0, 0, -3.0]])
    B = np.array([[0.0, 0.0], [1.2, -0.4], [0.5, 0.9], [1.5, -1.0]])
    C = np.array([[1.0, 0, 0.6, 0], [0.3, 0, 0, 1.0]])
    Ts, N = 0.01, 40_000
    u, y = steps_record(A, B, C, Ts, N, np.random.default_rng(8), span=(0.5, 3.0))
    f = fit_ss([(u, y)], [4], names_in=["u1", "u2"], names_out=["y1", "y2"],
               units=(["V", "V"], ["rad", "rad"]), Ts=Ts, continuous=True, pem=False, x0=True,
               offset=False, direct=False)
    assert f.structure == "coupled" and f.status == "converged"
    assert f.fit.residuals.size == 2 * N
    assert_poles_hold(f.poles, np.linalg.eigvals(A), rel=0.01)
