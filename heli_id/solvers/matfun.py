"""Functions of the small matrices of a fit, in numpy: the exponential (every kind's exact
ZOH and its derivatives), the principal logarithm (a discrete start brought to continuous
time) and the block-diagonal join. Here rather than :mod:`scipy.linalg`, whose import alone
costs a fast fit a quarter of a second, and whose general routines spend milliseconds on a
3 × 3 matrix when the BLAS runs threads."""

from __future__ import annotations

import math

import numpy as np


def expm_small(M: np.ndarray) -> np.ndarray:
    """e^M of a small matrix: scaling and squaring of an 18-term Taylor series (relative error
    ~1e-15 once ‖M/2^s‖ ≤ 1/2); NaN where M is not finite (a trial step gone to inf). The
    fits call it hundreds of times."""
    norm = float(np.max(np.sum(np.abs(M), axis=1), initial=0.0))
    if not math.isfinite(norm):              # a trial step gone to inf: no exponential
        return np.full(np.shape(M), np.nan)
    sq = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    A = M / (2.0 ** sq)
    E = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, 19):
        term = term @ A / k
        E = E + term
    for _ in range(sq):
        E = E @ E
    return E


def logm(M: np.ndarray) -> np.ndarray:
    """The principal matrix logarithm by inverse scaling and squaring, in numpy: square roots
    (Denman–Beavers) until ‖X − I‖₁ ≤ ¼, then the series of log(I + E) to rounding, times 2^s
    (Higham, *Functions of Matrices*, §11.5: the few-state matrices of a subspace start, an
    integrator's Jordan block included, without scipy.linalg's import). A matrix with an
    eigenvalue on the closed negative real axis (no real logarithm) goes to scipy's."""
    M = np.asarray(M, float)
    n = M.shape[0]
    lam = np.linalg.eigvals(M)
    if np.any((np.abs(lam.imag) <= 1e-12 * np.maximum(np.abs(lam), 1e-300)) & (lam.real <= 0)):
        from scipy.linalg import logm as scipy_logm

        return scipy_logm(M)
    I = np.eye(n)
    X, s = M.copy(), 0
    while np.max(np.sum(np.abs(X - I), axis=0)) > 0.25 and s < 60:
        Y, Z = X, I
        for _ in range(100):
            Yn, Zn = 0.5 * (Y + np.linalg.inv(Z)), 0.5 * (Z + np.linalg.inv(Y))
            done = np.max(np.abs(Yn - Y)) <= 1e-15 * max(1.0, np.max(np.abs(Yn)))
            Y, Z = Yn, Zn
            if done:
                break
        X, s = Y, s + 1
    E = X - I
    L, P = np.zeros_like(E), I
    for k in range(1, 60):
        P = P @ E
        term = ((-1) ** (k + 1) / k) * P
        L += term
        if np.max(np.abs(term)) <= 1e-17 * max(1.0, np.max(np.abs(L))):
            break
    return L * 2.0 ** s


def block_diag(*blocks: np.ndarray) -> np.ndarray:
    """The matrices on the diagonal of one (scipy.linalg.block_diag)."""
    rows, cols = sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)
    out, r, c = np.zeros((rows, cols)), 0, 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out
