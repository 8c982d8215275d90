"""The exact zero-order-hold simulation of ``fit tf`` (:mod:`heli_id.kinds.tf`): the
denominator's parameterisation, the sampled states of 1/A (their recursion), the free
responses' basis, the regressors Ψ, and the refined instrumental-variable start (SRIVC)."""

from __future__ import annotations

import math

import numpy as np

from heli_id.solvers.matfun import expm_small
from heli_id.solvers.recursion import held_input_states, state_recursion


ZETAS = (0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 1.0, 1.5, 3.0, 10.0)


# ------------------------------------------------------------------------- polynomials
def den_from_theta(theta) -> np.ndarray:
    """A(s) = Π (s² + e^θ₀ s + e^θ₁) [· (s + e^θ_last)]; returns [1, a_1 … a_N]."""
    theta = np.asarray(theta, float)
    A = np.array([1.0])
    for k in range(theta.size // 2):
        A = np.convolve(A, [1.0, math.exp(theta[2 * k]), math.exp(theta[2 * k + 1])])
    if theta.size % 2:
        A = np.convolve(A, [1.0, math.exp(theta[-1])])
    return A


def theta_from_poles(poles) -> np.ndarray:
    """Inverse of :func:`den_from_theta` (complex pairs, then real poles paired by magnitude);
    poles with Re ≥ 0 are moved just into the left half plane."""
    p = np.asarray(poles, complex)
    p = np.where(p.real < 0, p, -np.abs(p.real) - 1e-6 * (1 + np.abs(p)) + 1j * p.imag)
    cplx = sorted([q for q in p if q.imag > 1e-12 * max(1.0, abs(q))], key=abs)
    real = sorted([q.real for q in p if abs(q.imag) <= 1e-12 * max(1.0, abs(q))], key=abs)
    th = []
    for q in cplx:
        th += [math.log(-2 * q.real), math.log(abs(q) ** 2)]
    while len(real) >= 2:
        r1, r2 = real.pop(0), real.pop(0)
        th += [math.log(-(r1 + r2)), math.log(r1 * r2)]
    if real:
        th += [math.log(-real[0])]
    return np.array(th)


def theta_from_den(A) -> np.ndarray:
    return theta_from_poles(np.roots(np.asarray(A, float)))


def quad_theta(wn: float, zeta: float) -> list[float]:
    """θ of the factor s² + 2ζω s + ω² (ζ > 1: a real pair)."""
    return [math.log(2 * zeta * wn), math.log(wn * wn)]


# ------------------------------------------------------------------------- exact ZOH
def companion(A) -> np.ndarray:
    """Controllable canonical A_c of 1/A(s), state (ξ, ξ', …, ξ^(N−1))."""
    N = len(A) - 1
    Ac = np.zeros((N, N))
    Ac[:-1, 1:] = np.eye(N - 1)
    Ac[-1, :] = -np.asarray(A[1:], float)[::-1]
    return Ac


def zoh_blocks(A, T: float, frac: float = 0.0):
    """(Φ, Γ_0, Γ_1) of the exact ZOH discretisation with a fractional delay f·T."""
    expm = expm_small
    Ac = companion(A)
    N = Ac.shape[0]
    Mx = np.zeros((N + 1, N + 1))
    Mx[:N, :N] = Ac
    Mx[N - 1, N] = 1.0
    if frac <= 0.0:
        E = expm(Mx * T)
        return E[:N, :N], E[:N, N].copy(), np.zeros(N)
    E1 = expm(Mx * (1 - frac) * T)
    E2 = expm(Mx * frac * T)
    return E1[:N, :N] @ E2[:N, :N], E1[:N, N].copy(), E1[:N, :N] @ E2[:N, N]


def state_blocks(A, T: float, delay: float = 0.0):
    """(Φ, Γ_0, Γ_1, d) of the held input with the delay τ = (d + f)T."""
    d = int(math.floor(delay / T + 1e-12))
    f = delay / T - d
    f = 0.0 if f < 1e-12 else f
    Phi, G0, G1 = zoh_blocks(np.asarray(A, float), T, f)
    return Phi, G0, G1, d


def sampled_states(A, u, T: float, delay: float = 0.0) -> np.ndarray:
    """(n × N) samples of ξ^(m), m < N: x_k = Φ x_(k−1) + Γ_0 u_(k−1−d) + Γ_1 u_(k−2−d), x_0 = 0."""
    Phi, G0, G1, d = state_blocks(A, T, delay)
    n = u.size
    q = np.r_[np.zeros(d + 1), u][:n]
    return held_input_states(Phi, G0, G1, q)


def free_basis(A, T: float, n: int) -> np.ndarray:
    """n × N basis of the sampled free responses of 1/A(s): the impulse responses of z^(−j)/D,
    f_j[k] = h[k − j]. The impulse response h of 1/D continued backwards is a free response
    with h[1 − N … −1] = 0, h[0] = 1, so g[m] = h[m − N + 1] = ξ_m of the sampled system from
    the initial state z* with e₁ᵀΦ^m z* = δ_(m, N−1) (m < N), run by the same recursion as the
    forced states; it stops once it has decayed below 10⁻²⁰ of its start (zero beyond). An
    error in z* only mixes the free responses (the span, and so every fit, is unchanged): the
    basis is as accurate as the states (direct-form or cascaded sections of poles near z = 1
    lose ~1e-10 relative here)."""
    A = np.asarray(A, float)
    N = len(A) - 1
    Phi = zoh_blocks(A, T)[0]
    rho = float(np.max(np.abs(np.exp(np.roots(A) * T))))
    m = n + N - 1
    if rho < 1:
        m = min(m, 2 * N + 64 + int(math.ceil(-46.0 * N / math.log(max(rho, 1e-300)))))
    O = np.empty((N, N))
    row = np.eye(N)[0]
    for k in range(N):
        O[k] = row
        row = row @ Phi
    impulse = np.zeros(m)
    impulse[0] = 1.0
    g = np.r_[held_input_states(Phi, np.linalg.solve(O, np.eye(N)[-1]), None, impulse)[:, 0],
              np.zeros(max(0, n + N - 1 - m))]
    return np.column_stack([g[N - 1 - j:N - 1 - j + n] for j in range(N)])


def regressors(A, u, T: float, M: int, x0: str = "estimate", delay: float = 0.0,
               offset: bool = False, every: int = 1) -> np.ndarray:
    """Ψ(a): columns for b_0 … b_M (descending powers of s), the N free-response columns
    (``x0 = "estimate"``) and a constant (``offset``): ŷ = Ψβ exactly. ``every``: only the
    rows of samples 0, e, 2e, … (the same numbers, computed without the others)."""
    A = np.asarray(A, float)
    N, n = len(A) - 1, u.size
    d = int(math.floor(delay / T + 1e-12))
    f = 0.0 if delay / T - d < 1e-12 else delay / T - d
    X = sampled_states(A, u, T, delay) if every == 1 else rows_of_states(A, u, T, delay, every)
    rows = X.shape[0]
    p = M + 1 + (N if x0 == "estimate" else 0) + (1 if offset else 0)
    out = np.empty((rows, p), order="F")   # column-major: the solver reads it by columns
    for i in range(M + 1):                 # b_i multiplies s^(M−i) ξ
        m = M - i
        if m < N:
            out[:, i] = X[:, m]
        else:                              # s^N ξ = u(t − τ) − Σ a_j ξ^(N−j)
            out[:, i] = (np.r_[np.zeros(d + (1 if f > 0 else 0)), u][:n][::every]
                         - X @ A[1:][::-1])
    if x0 == "estimate":
        out[:, M + 1:M + 1 + N] = free_basis(A, T, n) if every == 1 else \
            rows_of_free_basis(A, T, n, every)
    if offset:
        out[:, -1] = 1.0
    return out


def rows_of_states(A, u, T: float, delay: float, every: int) -> np.ndarray:
    """:func:`sampled_states` at samples 0, e, 2e, … only (e = ``every``): with w_i = Γ_0 q_i +
    Γ_1 q_(i−1) the recursion's input, x_(be) = Φ^e x_((b−1)e) + Σ_(j<e) Φ^j w_(be−j); the
    windowed sums are one matrix product over the record, the recursion runs over the rows
    alone. The same terms as the sample-by-sample loop, grouped by windows."""
    Phi, G0, G1, d = state_blocks(A, T, delay)
    n, N, e = u.size, Phi.shape[0], int(every)
    q = np.r_[np.zeros(d + 1), u][:n]
    nb = -(-n // e)
    H0, H1, P = np.empty((e, N)), np.empty((e, N)), np.eye(N)
    for j in range(e):                     # H_j = Φ^j Γ; P ends at Φ^e
        H0[j], H1[j] = P @ G0, P @ G1
        P = P @ Phi
    W = np.r_[np.zeros(e - 1), q][:nb * e].reshape(nb, e) @ H0[::-1]
    if np.any(G1):
        W += np.r_[np.zeros(e), q][:nb * e].reshape(nb, e) @ H1[::-1]
    return state_recursion(P, W)


def rows_of_free_basis(A, T: float, n: int, every: int) -> np.ndarray:
    """:func:`free_basis` at samples 0, e, 2e, … only: column j is the first state of
    Φ^(N−1−j+be)·z*, run over the rows with Φ^e, zero where :func:`free_basis` stops."""
    A = np.asarray(A, float)
    N, e = len(A) - 1, int(every)
    Phi = zoh_blocks(A, T)[0]
    O, row = np.empty((N, N)), np.eye(N)[0]
    for k in range(N):
        O[k] = row
        row = row @ Phi
    z = np.linalg.solve(O, np.eye(N)[-1])
    rho = float(np.max(np.abs(np.exp(np.roots(A) * T))))
    m = n + N - 1
    if rho < 1:
        m = min(m, 2 * N + 64 + int(math.ceil(-46.0 * N / math.log(max(rho, 1e-300)))))
    nb = -(-n // e)
    Pe = np.linalg.matrix_power(Phi, e)
    out = np.zeros((nb, N))
    v = {N - 1: z}
    for k in range(N - 2, -1, -1):        # v_j = Φ^(N−1−j) z*
        v[k] = Phi @ v[k + 1]
    for j in range(N):
        idx = N - 1 - j + e * np.arange(nb)
        live = int(np.count_nonzero(idx < m))
        if live:
            g = np.r_[v[j][None, :], state_recursion(Pe, np.zeros((live - 1, N)), v[j])]
            out[:live, j] = g[:live, 0]
    return out


# ------------------------------------------------------------------------- FOH (SRIVC)
def foh_filter_states(A, w, T: float) -> np.ndarray:
    """(n × N) samples of s^m/A(s)·w(t), m < N, w interpolated linearly between samples."""
    expm = expm_small
    A = np.asarray(A, float)
    N = len(A) - 1
    Mx = np.zeros((N + 2, N + 2))
    Mx[:N, :N] = companion(A)
    Mx[N - 1, N] = 1.0
    Mx[N, N + 1] = 1.0
    E = expm(Mx * T)
    Phi, G, L = E[:N, :N], E[:N, N], E[:N, N + 1] / T
    # x_k = Φ x_(k−1) + L w_k + (G − L) w_(k−1), x_0 = 0
    return held_input_states(Phi, L, G - L, np.r_[0.0, w[1:]])


def srivc(u, y, T: float, N: int, M: int, A0, x0: str = "estimate", offset: bool = False,
          iters: int = 30, tol: float = 1e-6):
    """Simplified refined instrumental variables for CT models, with the initial-condition
    (and offset) terms as extra regressors; returns the denominator and its iterations."""
    A, B, n = np.asarray(A0, float), None, y.size
    for k in range(iters):
        Uf = regressors(A, u, T, N, "zero")[:, ::-1]                 # s^m/Â u, m = 0 … N
        Yf = foh_filter_states(A, y, T)
        Xf = Yf if B is None else foh_filter_states(A, regressors(A, u, T, M, "zero") @ B, T)
        yN = y - Yf @ A[1:][::-1]
        G = free_basis(A, T, n) if x0 == "estimate" else np.zeros((n, 0))
        if offset:
            G = np.column_stack([G, regressors(A, np.ones(n), T, 0, "zero")[:, 0]])
        phi = np.column_stack([-Yf[:, ::-1], Uf[:, :M + 1][:, ::-1], G])
        zeta = np.column_stack([-Xf[:, ::-1], Uf[:, :M + 1][:, ::-1], G])
        d = np.where((dn := np.linalg.norm(phi, axis=0)) > 0, dn, 1.0)
        th = np.linalg.lstsq((zeta / d).T @ (phi / d), (zeta / d).T @ yN, rcond=None)[0] / d
        Anew, B = np.r_[1.0, th[:N]], th[N:N + M + 1]
        if not np.all(np.isfinite(Anew)):
            break
        p = np.roots(Anew)
        if np.any(p.real >= 0):                                    # keep the filter stable
            Anew = np.real(np.poly(np.where(p.real < 0, p, -np.abs(p.real) - 1e-6 + 1j * p.imag)))
        step = np.linalg.norm(Anew - A) / np.linalg.norm(A)
        A = Anew
        if step < tol:
            return A, k + 1
    return A, iters
