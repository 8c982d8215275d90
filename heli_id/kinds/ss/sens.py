"""Exact Jacobians of the state-space fits: forward sensitivities of the discrete recursion.

Every parameterisation of :mod:`heli_id.kinds.ss` (the full one, every entry free; the
block-diagonal canonical one) is **affine** in its parameters θ: each of A, B, C, D, K, x₀
and y₀ is a constant plus a linear combination of the θ_k. The derivatives ∂M/∂θ_k are then
``unpack(e_k) − unpack(0)`` exactly, computed once per parameterisation (:func:`basis`).

A continuous model is discretised by the exact zero-order hold, expm([[A, B], [0, 0]]·Ts);
its derivative along [[∂A, ∂B], [0, 0]] is the Fréchet derivative of the exponential
(Van Loan 1978: the exponential of a block-triangular matrix, :func:`zoh_derivatives`).
Along the record

    x₀ = x0,        x_(k+1) = A_d x_k + B_d u_k,              ŷ_k = C x_k + D u_k + y₀
    s₀ = ∂x0/∂θ,    s_(k+1) = A_d s_k + ∂A_d x_k + ∂B_d u_k,    ∂ŷ_k = ∂C x_k + C s_k + ∂D u_k + ∂y₀

one sensitivity recursion per parameter that moves the state (the others enter ŷ directly),
all of them one recursion of A_d with a column per parameter, run by the compiled loop of
:mod:`heli_id.solvers.recursion` (a column at a time by the blocked matrix products without a
compiler). The prediction-error fit differentiates its predictor the same way:
x_(k+1) = (A_d − K C) x_k + [B_d − K D, K]·[u_k; y_k − y₀], ŷ_k = C x_k + D u_k + y₀.
The Jacobian is that of the residuals to rounding, where finite differences lose half the
digits and cost a simulation per parameter.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from heli_id.solvers.matfun import expm_small as expm
from heli_id.solvers.recursion import state_recursion, state_recursion_cols


class Basis(NamedTuple):
    """∂M/∂θ of every matrix, stacked over the p parameters (x0: per record, p × n)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray | None
    x0: list[np.ndarray]
    offset: np.ndarray


def basis(unpack: Callable, p: int) -> Basis:
    """The derivatives of an affine parameterisation ``unpack(θ) -> Model``."""
    m0 = unpack(np.zeros(p))
    ms = [unpack(e) for e in np.eye(p)]

    def d(get):
        base = get(m0)
        return np.stack([get(m) - base for m in ms]) if p else np.zeros((0, *base.shape))
    nrec = len(m0.x0)
    return Basis(A=d(lambda m: m.A), B=d(lambda m: m.B), C=d(lambda m: m.C),
                 D=d(lambda m: m.D), K=None if m0.K is None else d(lambda m: m.K),
                 x0=[d(lambda m, r=r: m.x0[r]) for r in range(nrec)],
                 offset=d(lambda m: np.zeros(m.C.shape[0]) if m.offset is None else m.offset))


def zoh_derivatives(A, B, dA, dB, T: float):
    """(A_d, B_d, ∂A_d, ∂B_d) of the exact ZOH at T along every (∂A_k, ∂B_k). A direction
    in B alone gives ∂B_d = Γ·∂B (Γ = ∫₀ᵀ e^(Aτ) dτ, from the exponential of [[A, I], [0, 0]]·T);
    the others are the Fréchet derivatives of expm(M·T), M = [[A, B], [0, 0]], each the
    top-right block of the exponential of [[M, E_k], [0, M]]·T (Van Loan 1978): one small
    exponential per direction, not one of all of them stacked (whose size, and cost, grows
    with the square of the directions)."""
    n, m = B.shape
    p = dA.shape[0]
    touch_a = np.flatnonzero(np.any(dA.reshape(p, -1), axis=1))
    k_b = np.setdiff1d(np.flatnonzero(np.any(dB.reshape(p, -1), axis=1)), touch_a)
    d = n + m
    M = np.zeros((d, d))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T)
    Ad, Bd = E[:n, :n], E[:n, n:]
    dAd, dBd = np.zeros((p, n, n)), np.zeros((p, n, m))
    X = np.zeros((2 * d, 2 * d))
    X[:d, :d] = X[d:, d:] = M
    for k in touch_a:
        X[:n, d:d + n], X[:n, d + n:] = dA[k], dB[k]
        F = expm(X * T)
        dAd[k], dBd[k] = F[:n, d:d + n], F[:n, d + n:]
    if k_b.size:
        G = np.zeros((2 * n, 2 * n))
        G[:n, :n], G[:n, n:] = A, np.eye(n)
        Gam = expm(G * T)[:n, n:]
        dBd[k_b] = Gam @ dB[k_b]
    return Ad, Bd, dAd, dBd


def states(Ad: np.ndarray, W: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """x_k (N × n) of x_(k+1) = A_d x_k + W_k from x₀ = x0."""
    if W.shape[0] == 0:
        return np.zeros((0, Ad.shape[0]))
    Z = state_recursion(Ad, W, x0)
    return np.vstack([np.asarray(x0, float)[None, :], Z[:-1]])


class Discretised(NamedTuple):
    """The recursion's matrices (the predictor's, PEM) and their derivatives; ``v``-rows:
    the columns of the drive that are the outputs (PEM), else none."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dA: np.ndarray
    dB: np.ndarray
    dC: np.ndarray
    dD: np.ndarray
    dforce: np.ndarray     # p × n: a constant drive per parameter (PEM: −K ∂y₀)


def discretised(model, b: Basis) -> Discretised:
    S = model.setup
    if S.continuous:
        Ad, Bd, dAd, dBd = zoh_derivatives(model.A, model.B, b.A, b.B, S.Ts)
    else:
        Ad, Bd, dAd, dBd = model.A, model.B, b.A, b.B
    C, D = model.C, model.D
    p = b.A.shape[0]
    if not S.pem:
        return Discretised(Ad, Bd, C, D, dAd, dBd, b.C, b.D, np.zeros((p, S.n)))
    K = model.K
    Ap = Ad - K @ C
    Bp = np.hstack([Bd - K @ D, K])
    dAp = dAd - b.K @ C - K @ b.C
    dBp = np.concatenate([dBd - b.K @ D - K @ b.D, b.K], axis=2)
    Dp = np.hstack([D, np.zeros((S.l, S.l))])
    dDp = np.concatenate([b.D, np.zeros((p, S.l, S.l))], axis=2)
    return Discretised(Ap, Bp, C, Dp, dAp, dBp, b.C, dDp, -(b.offset @ K.T))


def drive(model, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The recursion's input: u, or [u, y − y₀] for the predictor (PEM)."""
    if not model.setup.pem:
        return u
    off = np.zeros(model.setup.l) if model.offset is None else model.offset
    return np.hstack([u, y - off])


def _recursion(model):
    """(A, B, C, D) of the recursion over the drive: the discrete model's, or its one-step
    predictor's (PEM)."""
    A, B, C, D = model.discrete()
    if model.setup.pem:
        K = model.K
        A, B = A - K @ C, np.hstack([B - K @ D, K])
        D = np.hstack([D, np.zeros((model.setup.l, model.setup.l))])
    return A, B, C, D


def trajectory(model, u, y, x0, recursion=None) -> np.ndarray:
    """x_k (N × n) of one record: the simulation's states (OE) or the predictor's (PEM)."""
    A, B, _, _ = recursion or _recursion(model)
    x0 = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    return states(A, drive(model, u, y) @ B.T, x0)


def simulate(model, u, y, x0) -> np.ndarray:
    """ŷ (N × l) of one record: the simulation (OE) or the one-step prediction (PEM)."""
    rec = _recursion(model)
    C, D = rec[2], rec[3]
    off = np.zeros(C.shape[0]) if model.offset is None else model.offset
    return trajectory(model, u, y, x0, rec) @ C.T + drive(model, u, y) @ D.T + off


def record_sensitivity(dz: Discretised, v, x0, dx0, doff):
    """ŷ without y₀ (N × l) and ∂ŷ/∂θ (N × l × p) of one record."""
    X = states(dz.A, v @ dz.B.T, x0)
    yhat = X @ dz.C.T + v @ dz.D.T
    N, n = X.shape
    l, p = dz.C.shape[0], dz.dA.shape[0]
    q = v.shape[1]

    def per_sample(Z, dM):        # Z (N × c) times every ∂M_j (p × r × c): N × r × p
        return (Z @ dM.transpose(2, 1, 0).reshape(Z.shape[1], -1)).reshape(
            Z.shape[0], dM.shape[1], p)
    # the direct part, every parameter at once: ∂C x + ∂D v + ∂y₀
    dY = per_sample(X, dz.dC)
    if np.any(dz.dD):
        dY += per_sample(v, dz.dD)
    if np.any(doff):
        dY += doff.T[None]
    if N > 1 and (np.any(dz.dA) or np.any(dz.dB) or np.any(dz.dforce) or np.any(dx0)):
        # W[t, r, j] = (∂A_j x_t + ∂B_j v_t + force_j)[r]: the sensitivities of every
        # parameter are one recursion of A_d with p columns (those of C, D, y₀ stay 0)
        W = per_sample(X[:-1], dz.dA)
        if np.any(dz.dB):
            W += per_sample(v[:-1], dz.dB)
        if np.any(dz.dforce):
            W += dz.dforce.T[None]
        s0 = np.ascontiguousarray(dx0.T)
        Ssens = np.concatenate([s0[None], state_recursion_cols(dz.A, W, s0)])
        for c in range(n):                  # C·s_t, a state at a time (n is small)
            dY += dz.C[None, :, c, None] * Ssens[:, None, c, :]
    return yhat, dY


def residual_jacobian(model, b: Basis, records, weights=None):
    """(r, J): the weighted residuals y − ŷ of every record (rows sample by sample, the
    outputs of one sample together, as :func:`heli_id.kinds.ss.residuals`) and ∂r/∂θ."""
    S = model.setup
    w = np.ones(S.l) if weights is None else np.asarray(weights, float)
    dz = discretised(model, b)
    off = np.zeros(S.l) if model.offset is None else model.offset
    rs, Js = [], []
    for r, (u, y) in enumerate(records):
        x0 = model.x0[r] if model.x0 else np.zeros(S.n)
        yhat, dY = record_sensitivity(dz, drive(model, u, y), x0, b.x0[r], b.offset)
        rs.append(((y - yhat - off) * w).ravel())
        Js.append(-(dY * w[None, :, None]).reshape(-1, dY.shape[2]))
    return np.concatenate(rs), np.vstack(Js)
