"""The numerics written here instead of imported from scipy (issue 25), checked against scipy
and against extended precision: the linear recursions, the ZOH states of fit tf, the ARX
decimation filter, the χ² and Student-t functions."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.solvers import recursion
from heli_id.solvers.distributions import chi2_sf, t_ppf


@pytest.fixture(params=["compiled", "numpy"])
def kernel(request, monkeypatch):
    if request.param == "numpy":
        monkeypatch.setattr(recursion, "_kernel", [None])
    return request.param


@pytest.mark.parametrize("b, a", [([0.5, 0.2], [1, -1.5, 0.7]), ([1.0], [1, -0.99]),
                                  ([0, 0, 0.3, 0.1], [1, -2.4, 1.91, -0.504]),
                                  ([1, 2, 3], [1, -0.5]), ([2.0], [1.0])])
@pytest.mark.parametrize("n", [7, 40, 3001])
def test_lfilter_and_lfiltic_are_scipys(kernel, b, a, n):
    from scipy import signal

    x = np.random.default_rng(n).standard_normal(n)
    y = signal.lfilter(b, a, x)
    np.testing.assert_allclose(recursion.lfilter(b, a, x), y, rtol=0, atol=1e-11 * abs(y).max())
    if len(a) > 1:
        past_y, past_x = [0.3, -0.2, 0.1][:len(a) - 1], [0.5, 0.1, 0.2][:len(b) - 1]
        zi = recursion.lfiltic(b, a, past_y, past_x)
        np.testing.assert_allclose(zi, signal.lfiltic(b, a, past_y, past_x), atol=1e-15)
        y1, z1 = signal.lfilter(b, a, x, zi=zi)
        y2, z2 = recursion.lfilter(b, a, x, zi=zi)
        np.testing.assert_allclose(y2, y1, rtol=0, atol=1e-11 * abs(y1).max())
        np.testing.assert_allclose(z2, z1, rtol=0, atol=1e-11 * abs(y1).max())


def test_zoh_states_keep_extended_precision_at_1_khz(kernel):
    """A 4th-order CE150-like model sampled at 1 kHz: the sampled states ξ … ξ''' against the
    same recursion in long double (the second-order sections the code had lost 7e-9 on ξ''')."""
    from heli_id.kinds.tf import companion, sampled_states

    A = np.real(np.poly([-2 + 5j, -2 - 5j, -30, -0.5]))
    T, n, N = 1e-3, 6000, 4
    u = np.repeat(np.random.default_rng(0).uniform(-1, 1, n // 37 + 1), 37)[:n]
    M = np.zeros((N + 1, N + 1), np.longdouble)
    M[:N, :N] = companion(A)
    M[N - 1, N] = 1
    M *= np.longdouble(T)
    E = np.eye(N + 1, dtype=np.longdouble)
    term = E.copy()
    for k in range(1, 30):
        term = term @ M / k
        E = E + term
    x = np.zeros(N, np.longdouble)
    ref = np.zeros((n, N), np.longdouble)
    for k in range(1, n):
        x = E[:N, :N] @ x + E[:N, N] * np.longdouble(u[k - 1])
        ref[k] = x
    ref = ref.astype(float)
    err = np.abs(sampled_states(A, u, T) - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert err.max() < 1e-12, err


def test_the_free_basis_spans_the_free_responses():
    """Every free response e₁ᵀΦᵏz lies in the span of the basis to rounding, and f_j is the
    impulse response of z^(−j)/D (f_j[k] = 0 for k < j, f_j[j] = 1)."""
    from heli_id.kinds.tf import free_basis, zoh_blocks

    A = np.array([1.0, 1.2, 4.0, 2.0])
    F = free_basis(A, 0.02, 500)
    for j in range(3):
        assert np.all(F[:j, j] == 0) and F[j, j] == pytest.approx(1.0, abs=1e-12)
    Phi = zoh_blocks(A, 0.02)[0]
    z, resp = np.array([0.3, -1.0, 2.0]), []
    for _ in range(500):
        resp.append(z[0])
        z = Phi @ z
    resp = np.array(resp)
    c = np.linalg.lstsq(F, resp, rcond=None)[0]
    assert np.abs(F @ c - resp).max() < 1e-12 * np.abs(resp).max()


@pytest.mark.parametrize("q", [2, 3, 7, 40])
def test_downsample_is_resample_poly(q):
    from scipy.signal import firwin, resample_poly

    from heli_id.kinds.arx.estimator import downsample

    x = np.cumsum(np.random.default_rng(q).standard_normal(1234))
    ref = resample_poly(x, 1, q, window=firwin(20 * q + 1, 1.0 / q, window="hamming"),
                        padtype="edge")
    np.testing.assert_allclose(downsample(x, q), ref, rtol=0, atol=1e-13 * abs(ref).max())


def test_chi2_and_t_are_scipys():
    from scipy.special import chdtrc, stdtrit

    for k in (1, 2, 3, 5, 25, 51, 200):
        for x in (0.01, 0.5, 1, 3, 10, 25, 50, 150, 400):
            ref = chdtrc(k, x)
            assert chi2_sf(k, x) == pytest.approx(ref, rel=1e-12, abs=1e-300)
    for df in (1, 2, 3, 7, 30, 1000, 2999, 3000, 1e4, 199994, 1e7):
        for p in (0.6, 0.9, 0.975, 0.995, 0.9995, 0.025):
            assert t_ppf(df, p) == pytest.approx(stdtrit(df, p), rel=1e-10)
