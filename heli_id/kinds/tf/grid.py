"""The concentrated cost V(a) of many denominators at once, for the multi-start's grids of
``fit tf`` (:mod:`heli_id.kinds.tf`).

The same numbers as :func:`heli_id.kinds.tf.cost` point by point (the exact ZOH simulation,
the free responses, the projection of y on Ψ(a)), computed for a batch of K denominators in a
few array operations: the K matrix exponentials as one stacked scaling-and-squaring Taylor
series, the K forced and K free responses in one compiled call each
(:func:`heli_id.solvers.recursion.held_input_states_many`), and ‖y − Ψβ‖ as the last diagonal
entry of the R factor of [Ψ | y] (Householder QR, stacked; column scaling does not change it)
where Ψ has full rank; a point whose Ψ is rank-deficient (|R_kk| ≤ RANK_TOL·max), a record
shorter than twice Ψ's columns, and a point the batch does not give a finite cost go through
:func:`heli_id.kinds.tf.cost` itself, whose least squares decides there.
A grid of a few hundred points then costs a few dozen Python calls instead of a few thousand;
the batch is cut into chunks of a bounded size on long records. A chunk the batch cannot
handle (a singular observability matrix of some point) is evaluated point by point.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.solvers.recursion import held_input_states_many

CHUNK_VALUES = 4_000_000       # doubles per chunk of Ψ's (about 32 MB)
ROWS = 2048                    # rows per block of the tall QR
RANK_TOL = 1e-10               # |R_kk| below this times the largest: Ψ taken as rank-deficient


def expm_many(M: np.ndarray) -> np.ndarray:
    """e^M of each of a stack of small matrices (K × n × n): the scaling and squaring of
    :func:`heli_id.solvers.matfun.expm_small`, each matrix with its own number of squarings."""
    norm = np.max(np.sum(np.abs(M), axis=2), axis=1)
    with np.errstate(divide="ignore"):
        sq = np.where(norm > 0.5, np.ceil(np.log2(norm / 0.5)), 0.0).astype(int)
    A = M / (2.0 ** sq)[:, None, None]
    E = np.broadcast_to(np.eye(M.shape[1]), M.shape).copy()
    term = E.copy()
    for k in range(1, 19):
        term = term @ A / k
        E = E + term
    for i in range(int(sq.max(initial=0))):
        E = np.where((sq > i)[:, None, None], E @ E, E)
    return E


def _blocks(dens: np.ndarray, T: float, frac: float):
    """(Φ, Γ_0, Γ_1) of every denominator (rows of ``dens``), as :func:`zoh_blocks`."""
    K, N = dens.shape[0], dens.shape[1] - 1
    Mx = np.zeros((K, N + 1, N + 1))
    Mx[:, :N - 1, 1:N] = np.eye(N - 1)
    Mx[:, N - 1, :N] = -dens[:, 1:][:, ::-1]
    Mx[:, N - 1, N] = 1.0
    if frac <= 0.0:
        E = expm_many(Mx * T)
        return E[:, :N, :N], E[:, :N, N], None
    E1, E2 = expm_many(Mx * (1 - frac) * T), expm_many(Mx * frac * T)
    return (E1[:, :N, :N] @ E2[:, :N, :N], E1[:, :N, N],
            (E1[:, :N, :N] @ E2[:, :N, N:N + 1])[:, :, 0])


def _free_responses(Phi: np.ndarray, poles: np.ndarray, T: float, n: int) -> np.ndarray:
    """K × (n + N − 1) impulse responses g of 1/D, continued backwards (the basis of
    :func:`heli_id.kinds.tf.zoh.free_basis`), cut to zero where that function stops."""
    K, N = Phi.shape[0], Phi.shape[1]
    O = np.empty((K, N, N))
    row = np.broadcast_to(np.eye(N)[0], (K, N)).copy()
    for k in range(N):
        O[:, k] = row
        row = np.einsum("ki,kij->kj", row, Phi)
    zstar = np.linalg.solve(O, np.broadcast_to(np.eye(N)[-1], (K, N))[..., None])[..., 0]
    total = n + N - 1
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        rho = np.max(np.abs(np.exp(poles * T)), axis=1)
        m = np.where(rho < 1, 2 * N + 64 + np.ceil(-46.0 * N / np.log(np.maximum(rho, 1e-300))),
                     total)
    m = np.minimum(np.nan_to_num(m, nan=total, posinf=total), total).astype(int)
    impulse = np.zeros(int(m.max(initial=1)))
    impulse[0] = 1.0
    g = np.zeros((K, total))
    g[:, :impulse.size] = held_input_states_many(Phi, zstar, None, impulse)[:, :, 0]
    g[np.arange(total)[None, :] >= m[:, None]] = 0.0
    return g


def _chunk_costs(s, dens: np.ndarray, poles: np.ndarray) -> np.ndarray:
    u, y, T, N, M = s.u, s.y, s.T, s.N, s.M
    n = u.size
    d = int(math.floor(s.delay / T + 1e-12))
    f = 0.0 if s.delay / T - d < 1e-12 else s.delay / T - d
    Phi, G0, G1 = _blocks(dens, T, f)
    X = held_input_states_many(Phi, G0, G1, np.r_[np.zeros(d + 1), u][:n])
    p = M + 1 + (N if s.x0 == "estimate" else 0) + (1 if s.offset else 0)
    P = np.empty((dens.shape[0], p + 1, n))     # column by column: Ψ's columns, then y
    for i in range(M + 1):                 # b_i multiplies s^(M−i) ξ, M − i < N
        P[:, i] = X[:, :, M - i]
    if s.x0 == "estimate":
        g = _free_responses(Phi if f == 0.0 else _blocks(dens, T, 0.0)[0], poles, T, n)
        for j in range(N):
            P[:, M + 1 + j] = g[:, N - 1 - j:N - 1 - j + n]
    if s.offset:
        P[:, p - 1] = 1.0
    P[:, p] = y
    R = tall_r(P)
    dg = np.abs(np.diagonal(R[:, :p, :p], axis1=1, axis2=2))
    c = R[:, p, p] ** 2
    c[dg.min(axis=1) <= RANK_TOL * dg.max(axis=1)] = np.nan   # Ψ rank-deficient: see costs
    return c


def tall_r(P: np.ndarray, rows: int = ROWS) -> np.ndarray:
    """R of the QR of each P[k]ᵀ (P: K × c × n, the n × c matrices stored by columns), by
    Householder QR of blocks of ``rows`` rows and again of the blocks' stacked R factors
    (TSQR, Demmel et al. 2012: as backward stable as one QR, each block's sweep in cache)."""
    K, c, n = P.shape
    nb = -(-n // rows)
    if nb <= 1:
        return np.linalg.qr(P.transpose(0, 2, 1), mode="r")
    B = np.zeros((K, c, nb * rows))
    B[:, :, :n] = P
    R = np.linalg.qr(B.reshape(K, c, nb, rows).transpose(0, 2, 3, 1), mode="r")   # K, nb, c, c
    return tall_r(R.reshape(K, nb * c, c).transpose(0, 2, 1), rows)


def costs(s, thetas) -> np.ndarray:
    """V(θ) = min_β ‖y − Ψβ‖² of every row of ``thetas`` (the log-factor parameters of
    :func:`heli_id.kinds.tf.zoh.den_from_theta`), ‖y‖² where θ is absurd (|θ| > 60, poles
    beyond 10⁴·π/T, a simulation that is not finite), as :func:`heli_id.kinds.tf.cost`."""
    from heli_id.kinds.tf import cost
    from heli_id.kinds.tf.zoh import den_from_theta

    thetas = np.atleast_2d(np.asarray(thetas, float))
    p = s.M + 2 + (s.N if s.x0 == "estimate" else 0) + (1 if s.offset else 0)
    if s.every > 1 or s.u.size < 2 * p:    # rows of a long record: a few per point already;
        return np.array([cost(s, th) for th in thetas])     # a record too short for the QR
    K = thetas.shape[0]
    out = np.full(K, float(np.einsum("i,i->", s.y, s.y)))
    ok = ~np.any(np.abs(thetas) > 60, axis=1)
    idx = np.flatnonzero(ok)
    if not idx.size:
        return out
    dens = np.array([den_from_theta(th) for th in thetas[idx]])
    Ac = np.zeros((idx.size, s.N, s.N))
    Ac[:, 0, :] = -dens[:, 1:]
    Ac[:, 1:, :-1] = np.eye(s.N - 1)
    poles = np.linalg.eigvals(Ac)
    fast = np.max(np.abs(poles), axis=1) > 1e4 * np.pi / s.T
    idx, dens, poles = idx[~fast], dens[~fast], poles[~fast]
    step = max(1, CHUNK_VALUES // (s.u.size * (p + 2 * s.N)))
    for a in range(0, idx.size, step):
        sl = slice(a, a + step)
        try:
            with np.errstate(all="ignore"):
                c = _chunk_costs(s, dens[sl], poles[sl])
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            c = np.array([cost(s, th) for th in thetas[idx[sl]]])
        for k in np.flatnonzero(~np.isfinite(c)):    # not finite, or Ψ rank-deficient:
            c[k] = cost(s, thetas[idx[sl]][k])        # the point-by-point least squares
        out[idx[sl]] = np.where(np.isfinite(c), c, out[idx[sl]])
    return out
