"""fit ss's exact Jacobian (forward sensitivities of the discrete recursion) and its canonical
form's companion blocks, on simulated systems with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.kinds import ss
from heli_id.kinds.ss import canonical as cn
from heli_id.kinds.ss import sens
from heli_id.kinds.ss import subspace as sub
from heli_id.kinds.ss.fit import fit_ss


def _model(continuous: bool, pem: bool, rng) -> ss.Model:
    S = ss.Setup(n=4, m=2, l=2, Ts=0.05, continuous=continuous, pem=pem, x0=True,
                 offset=True, direct=True)
    A = np.array([[0, 1, 0, 0], [-2.25, -0.9, 0, 0], [0, 0, 0, 1], [0, 0, 0, -0.8]])
    if not continuous:
        A = ss.zoh(A, np.zeros((4, 1)), S.Ts)[0]
    return ss.Model(setup=S, A=A, B=rng.standard_normal((4, 2)),
                    C=np.array([[1.0, 0.0, 0.5, 0.0], [0.2, 0.0, 1.0, 0.3]]),
                    D=0.1 * rng.standard_normal((2, 2)),
                    K=0.05 * rng.standard_normal((4, 2)) if pem else None,
                    x0=[rng.standard_normal(4) for _ in range(2)],
                    offset=rng.standard_normal(2))


@pytest.mark.parametrize("continuous", [True, False])
@pytest.mark.parametrize("pem", [False, True])
def test_sensitivities_are_the_jacobian(continuous, pem):
    """The forward sensitivities equal central differences of the residuals (relative 2e-5:
    the differences' own error) in the full and in the canonical parameterisation, for
    output and prediction error, continuous (ZOH) and discrete; and the residuals are those
    of :func:`heli_id.kinds.ss.residuals`."""
    rng = np.random.default_rng(0)
    m = _model(continuous, pem, rng)
    S = m.setup
    recs = [(rng.standard_normal((200, 2)), rng.standard_normal((200, 2))) for _ in range(2)]
    modal, canon = cn.to_modal(m)
    forms = [(ss.pack_full(m), lambda th: ss.unpack_full(S, th, 2)),
             (cn.pack_canonical(modal, canon),
              lambda th: cn.unpack_canonical(S, canon, th, 2))]
    for theta, unpack in forms:
        b = sens.basis(unpack, theta.size)
        r, J = sens.residual_jacobian(unpack(theta), b, recs)
        assert np.allclose(r, ss.residuals(unpack(theta), recs), rtol=1e-10, atol=1e-10)
        Jc = np.empty_like(J)
        for k in range(theta.size):
            h = 1e-6 * max(1.0, abs(theta[k]))
            e = np.zeros(theta.size)
            e[k] = h
            Jc[:, k] = (ss.residuals(unpack(theta + e), recs)
                        - ss.residuals(unpack(theta - e), recs)) / (2 * h)
        assert np.abs(J - Jc).max() < 2e-5 * np.abs(J).max()


def test_the_canonical_form_is_the_same_model():
    """The companion-block form simulates the model it came from (to rounding) and keeps
    its poles."""
    rng = np.random.default_rng(1)
    m = _model(True, False, rng)
    recs = [(rng.standard_normal((300, 2)), np.zeros((300, 2))) for _ in range(2)]
    modal, canon = cn.to_modal(m)
    assert sum(s for s, _ in canon.blocks) == 4 and any(s == 2 for s, _ in canon.blocks)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(modal.A)),
                       np.sort_complex(np.linalg.eigvals(m.A)), atol=1e-9)
    for a, b in zip(ss.predict(modal, recs), ss.predict(m, recs)):
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


def test_a_near_double_pole_keeps_b_and_x0_of_the_signals_size():
    """Two real poles close together (−0.04, −0.06 1/s: s² + 0.1 s + 0.0024) behind one
    input, an initial state off rest: the modal form's nearly parallel eigenvectors gave
    B ≈ ±2.49 and x0 ≈ ±3 cancelling; the companion block gives the truth, a0, a1, the
    input's entry b and x0 within 3 standard errors and 2 % (x0: 5 %), the refinement
    converged, and every identifiable entry's error below its value."""
    a0, a1, b0 = 0.0024, 0.1, 0.05
    A = np.array([[0, 1], [-a0, -a1]])
    Ts, N = 0.02, 4000
    rng = np.random.default_rng(3)
    u = np.zeros((N, 1))
    k = 0
    while k < N:
        span = int(rng.uniform(2, 8) / Ts)
        u[k:k + span, 0] = rng.choice([-1.0, 0.0, 1.0])
        k += span
    x0 = np.array([0.2, 0.05])
    Ad, Bd = ss.zoh(A, np.array([[0.0], [b0]]), Ts)
    y = sub.simulate(sub.Discrete(Ad, Bd, np.array([[1.0, 0]]), np.zeros((1, 1))), u, x0)
    y = y + 0.01 * y.std() * rng.standard_normal(y.shape)
    f = fit_ss([(u, y)], [2], names_in=["u"], names_out=["y"], units=(["V"], ["rad"]), Ts=Ts,
               continuous=True, pem=False, x0=True, offset=False, direct=False)
    assert f.status == "converged"
    got = dict(zip(f.fit.names, zip(f.fit.values, f.fit.stderr)))
    truth = {"a0_x1": (a0, 0.02), "a1_x1": (a1, 0.02), "B_x2_u": (b0, 0.02),
             "x0_x1": (x0[0], 0.05), "x0_x2": (x0[1], 0.05)}
    for name, (value, rel) in truth.items():
        v, se = got[name]
        assert abs(v - value) < 3 * se, name
        assert abs(v - value) < rel * abs(value), name
        assert se < abs(v), name
    assert abs(got["B_x1_u"][0]) < 3 * got["B_x1_u"][1]       # the truth's 0
    poles = sorted(p["re"] for p in f.poles)
    assert poles == pytest.approx([-0.06, -0.04], rel=0.02)


@pytest.mark.parametrize("weighting", ["moesp", "cva", "n4sid"])
def test_every_subspace_weighting_recovers_a_noise_free_system(weighting):
    """PO-MOESP, CVA and N4SID weightings give the poles of a noise-free 2-input, 2-output,
    4-state record (a pair and two lags) to 1e-6 relative."""
    A = np.array([[0.0, 1.0, 0, 0], [-2.25, -0.9, 0, 0], [0, 0, -0.8, 0], [0, 0, 0, -3.0]])
    B = np.array([[0.0, 0.0], [1.2, -0.4], [0.5, 0.9], [1.5, -1.0]])
    C = np.array([[1.0, 0, 0.6, 0], [0.3, 0, 0, 1.0]])
    Ts = 0.05
    u = np.random.default_rng(2).standard_normal((2000, 2))
    Ad, Bd = ss.zoh(A, B, Ts)
    y = sub.simulate(sub.Discrete(Ad, Bd, C, np.zeros((2, 2))), u)
    U, s = sub.observability_basis([(u, y)], 8, weighting)
    assert s[4] < 1e-8 * s[0]                       # four states, no more
    Af, _ = sub.ac_from_basis(U, s, 4, 2)
    got = np.sort_complex(np.linalg.eigvals(Af))
    assert np.allclose(got, np.sort_complex(np.linalg.eigvals(Ad)), rtol=1e-6, atol=1e-8)
