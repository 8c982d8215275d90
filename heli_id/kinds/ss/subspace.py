"""Subspace identification (PO-MOESP) and the linear-in-parameters pieces of state space.

For records of inputs u (N×m) and outputs y (N×l) the block Hankel matrices of the past
(U_p, Y_p) and the future (U_f, Y_f), with i block rows each, are stacked and decomposed
(LQ, by QR of the transpose) into

    [U_f; U_p; Y_p; Y_f] = L·Q,     L lower block triangular,

and the column space of L_42 (the future outputs explained by the past, with the future
inputs projected out) is the extended observability matrix Γ_i: its singular values tell the
order n (Verhaegen 1994, PO-MOESP; Katayama, *Subspace Methods for System Identification*,
2005, §9.3). From Γ_i = U_n S_n^½: C = its first block row, A by the shift invariance
Γ_↑ A = Γ_↓ (least squares). B, D and the initial states of each record then enter the
simulated output linearly and come from one least-squares problem over every record
(:func:`fit_bdx0`). Several records are decomposed together: their Hankel columns are
concatenated (each record's columns are built within the record).

Simulation (:func:`simulate`) runs in blocks of L samples: inside a block the outputs are
the stacked observability matrix times the block's first state plus the block Toeplitz
matrix of Markov parameters times the block's inputs, so that the Python loop runs over
N/L block starts only.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from heli_id.solvers.metrics import fit_percent_columns

BLOCK = 32


class Discrete(NamedTuple):
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def _hankel(x: np.ndarray, start: int, rows: int, cols: int) -> np.ndarray:
    """Block Hankel matrix of x (N×d): block row r holds x[start + r : start + r + cols]."""
    d = x.shape[1]
    H = np.empty((rows * d, cols))
    for r in range(rows):
        H[r * d:(r + 1) * d] = x[start + r:start + r + cols].T
    return H


WEIGHTINGS = ("moesp", "cva", "n4sid")


def observability_basis(records: Sequence[tuple[np.ndarray, np.ndarray]], i: int,
                        weighting: str = "moesp"):
    """A basis of the extended observability matrix and the singular values it comes with,
    over records [(u, y), …]; ``i`` block rows for the past and for the future. From the
    LQ factor's rows of the future outputs [L_41 L_42 L_43] (future inputs | past | the rest):

    - ``moesp``: the SVD of L_42 (PO-MOESP);
    - ``cva``: of W·L_42, W = (L_42 L_42ᵀ + L_43 L_43ᵀ)^(−½) the future outputs' covariance
      with the future inputs projected out (canonical variates; the basis W⁻¹U);
    - ``n4sid``: of the oblique projection along the future inputs onto the past,
      [L_42 L_22⁻¹ L_21, L_42] (unweighted N4SID; Van Overschee & De Moor 1996, §4.3)."""
    blocks = []
    for u, y in records:
        cols = u.shape[0] - 2 * i + 1
        if cols < 1:
            raise ValueError(f"a record of {u.shape[0]} samples is too short for a horizon of "
                             f"{i} samples")
        blocks.append(np.vstack([_hankel(u, i, i, cols), _hankel(u, 0, i, cols),
                                 _hankel(y, 0, i, cols), _hankel(y, i, i, cols)]))
    H = np.hstack(blocks) / np.sqrt(sum(b.shape[1] for b in blocks))
    m, l = records[0][0].shape[1], records[0][1].shape[1]
    R = np.linalg.qr(H.T, mode="r").T             # H = R·Q, R lower triangular
    a, b = m * i, m * i + (m + l) * i             # U_f rows | past rows | Y_f rows
    L42 = R[b:b + l * i, a:b]
    if weighting == "cva":
        L43 = R[b:b + l * i, b:b + l * i]
        w, V = np.linalg.eigh(L42 @ L42.T + L43 @ L43.T)
        w = np.maximum(w, w.max(initial=0.0) * 1e-14)
        U, s, _ = np.linalg.svd((V / np.sqrt(w)) @ V.T @ L42, full_matrices=False)
        return (V * np.sqrt(w)) @ V.T @ U, s
    if weighting == "n4sid":
        L21, L22 = R[a:b, :a], R[a:b, a:b]
        P = np.linalg.lstsq(L22.T, L42.T, rcond=None)[0].T @ L21
        U, s, _ = np.linalg.svd(np.hstack([P, L42]), full_matrices=False)
        return U, s
    U, s, _ = np.linalg.svd(L42, full_matrices=False)
    return U, s


def ac_from_basis(U: np.ndarray, s: np.ndarray, n: int, l: int) -> tuple[np.ndarray, np.ndarray]:
    """A and C of order n from the observability basis (shift invariance, least squares)."""
    G = U[:, :n] * np.sqrt(s[:n])
    C = G[:l]
    A = np.linalg.lstsq(G[:-l], G[l:], rcond=None)[0]
    return A, C


def power_stack(A: np.ndarray, C: np.ndarray, L: int) -> np.ndarray:
    """[C; CA; …; CA^(L−1)] (lL × n)."""
    out = np.empty((L * C.shape[0], A.shape[0]))
    M = C.copy()
    for k in range(L):
        out[k * C.shape[0]:(k + 1) * C.shape[0]] = M
        M = M @ A
    return out


def _block_matrices(sys: Discrete, L: int):
    A, B, C, D = sys
    l, m = D.shape
    n = A.shape[0]
    P = np.empty((L, n, n))                           # A^0 … A^(L−1)
    P[0] = np.eye(n)
    for k in range(1, L):
        P[k] = P[k - 1] @ A
    O = (C @ P).reshape(L * l, n)                     # [C; CA; …]
    markov = np.concatenate([D[None], C @ P[:L - 1] @ B])          # L × l × m
    r, c = np.indices((L, L))
    T = np.where((r >= c)[:, :, None, None], markov[np.clip(r - c, 0, None)], 0.0)
    T = T.transpose(0, 2, 1, 3).reshape(L * l, L * m)
    AL = P[L - 1] @ A
    R = (P[::-1] @ B).transpose(1, 0, 2).reshape(n, L * m)         # [A^(L−1)B … B]
    return O, T, AL, R


def simulate(sys: Discrete, u: np.ndarray, x0: np.ndarray | None = None,
             block: int = BLOCK) -> np.ndarray:
    """Outputs (N×l) of x(k+1) = A x + B u, y = C x + D u from x(0) = x0."""
    A, B, C, D = sys
    N, m = u.shape
    l, n = C.shape
    L = max(1, min(block, N))
    nb = -(-N // L)
    up = np.zeros((nb * L, m))
    up[:N] = u
    Ub = up.reshape(nb, L * m).T                     # mL × nb
    O, T, AL, R = _block_matrices(sys, L)
    drive = R @ Ub                                   # n × nb
    X = np.empty((n, nb))
    x = np.zeros(n) if x0 is None else np.asarray(x0, float)
    for k in range(nb):
        X[:, k] = x
        x = AL @ x + drive[:, k]
    Y = O @ X + T @ Ub                               # lL × nb
    return Y.T.reshape(nb * L, l)[:N]


def fit_bdx0(A: np.ndarray, C: np.ndarray, records, *, m: int, x0: bool = True,
             offset: bool = False, direct: bool = True):
    """B, D (``direct``), the initial state of each record (``x0``) and a constant output
    offset (``offset``) by least squares on the simulated outputs, given A and C.

    Returns (B, D, [x0 per record], offset, fit % of the joint least squares)."""
    n, l = A.shape[0], C.shape[0]
    nrec = len(records)
    cols = []
    for r, (u, y) in enumerate(records):
        N = u.shape[0]
        parts = []
        for j in range(m):                            # responses to each B entry
            for a in range(n):
                Bj = np.zeros((n, m))
                Bj[a, j] = 1.0
                parts.append(simulate(Discrete(A, Bj, C, np.zeros((l, m))), u).ravel())
        if direct:
            for j in range(m):
                for b in range(l):
                    Dj = np.zeros((l, m))
                    Dj[b, j] = 1.0
                    parts.append((u @ Dj.T).ravel())
        O = power_stack(A, C, N) if x0 else np.zeros((N * l, 0))
        for q in range(nrec if x0 else 0):
            for a in range(n):
                parts.append(O[:, a] if q == r else np.zeros(N * l))
        if offset:
            for b in range(l):
                e = np.zeros((N, l))
                e[:, b] = 1.0
                parts.append(e.ravel())
        cols.append(np.column_stack(parts))
    Phi = np.vstack(cols)
    Y = np.concatenate([y.ravel() for _, y in records])
    theta = np.linalg.lstsq(Phi, Y, rcond=None)[0]
    k = 0
    B = theta[:n * m].reshape(m, n).T
    k = n * m
    D = np.zeros((l, m))
    if direct:
        D = theta[k:k + l * m].reshape(m, l).T
        k += l * m
    x0s = []
    for q in range(nrec):
        x0s.append(theta[k:k + n].copy() if x0 else np.zeros(n))
        k += n if x0 else 0
    off = theta[k:k + l] if offset else np.zeros(l)
    return B, D, x0s, off


def horizon(n_max: int, l: int, samples: int) -> int:
    """Block rows i of the Hankel matrices: enough for the largest order (i·l > n_max, with
    margin), few enough to leave columns."""
    i = max(n_max + 2, 2 * (n_max // max(l, 1)) + 4, 10)
    return int(min(i, max(n_max + 1, (samples // 4) // 2)))


class SubspaceModel(NamedTuple):
    sys: Discrete
    x0: list[np.ndarray]
    offset: np.ndarray
    singular_values: np.ndarray
    fit_percent: np.ndarray          # per output, over the records together


def subspace(records, n: int, *, i: int | None = None, x0: bool = True, offset: bool = False,
             direct: bool = True, basis=None) -> SubspaceModel:
    """The PO-MOESP model of order n of records [(u N×m, y N×l), …] (already shifted by
    the input delays): A, C from the subspace, B, D, x0, offset by least squares."""
    m, l = records[0][0].shape[1], records[0][1].shape[1]
    if basis is None:
        i = i or horizon(n, l, min(u.shape[0] for u, _ in records))
        basis = observability_basis(records, i)
    U, s = basis
    if n > U.shape[1]:
        raise ValueError(f"order {n} exceeds what a horizon of {U.shape[0] // l} samples "
                         "can reveal")
    A, C = ac_from_basis(U, s, n, l)
    B, D, x0s, off = fit_bdx0(A, C, records, m=m, x0=x0, offset=offset, direct=direct)
    sys = Discrete(A, B, C, D)
    fits = simulation_fit(sys, records, x0s, off)
    return SubspaceModel(sys, x0s, off, s, fits)


def simulation_fit(sys: Discrete, records, x0s, offset) -> np.ndarray:
    """Fit % per output of the simulated records, over the records together."""
    res, dev = [], []
    for (u, y), x in zip(records, x0s):
        yh = simulate(sys, u, x) + offset
        res.append(y - yh)
        dev.append(y - y.mean(axis=0))
    return fit_percent_columns(np.vstack(res), np.vstack(dev))
