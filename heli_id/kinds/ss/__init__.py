"""State-space models by output error or prediction error, from a subspace start.

    continuous:  ẋ = A x + B u,   y = C x + D u + y₀     (input held between samples: the
                                                          exact ZOH discretisation at Ts)
    discrete:    x(k+1) = A x(k) + B u(k),  y(k) = C x(k) + D u(k) + y₀

**Output error** (``oe``, MATLAB ``ssest`` with ``DisturbanceModel='none'``) minimises the
simulation error from an estimated initial state per record. **Prediction error** (``pem``)
minimises the one-step prediction error of the innovations form x(k+1) = A_d x + B_d u + K e
with the discrete innovations gain K estimated beside A, B, C, D.

The start is the PO-MOESP model of :mod:`heli_id.kinds.ss.subspace` (CVA and N4SID
weightings as further starts); it is refined in the full parameterisation (every entry free,
Levenberg–Marquardt of :mod:`heli_id.solvers.lm`: the similarity transforms are
directions the minimum-norm step does not move along), then brought to the **canonical,
identifiable form** of :mod:`heli_id.kinds.ss.canonical` (A block diagonal, a real pole or an
observer-companion block [[0, 1], [−a0, −a1]] per pair of poles, each block seen through one
reference output) and the optimum polished there. Every Jacobian is exact: the forward
sensitivities of the discrete recursion (:mod:`heli_id.kinds.ss.sens`). What is left — the
poles' a0, a1 or λ, B, the other entries of C, D, K, x₀, y₀ — is identifiable for a minimal
model whose blocks share no pole, and its covariance is s²(JᵀJ)⁻¹ of that polished fit
(:func:`heli_id.solvers.result.build_result`), replaced by the Newey–West sandwich when the
residuals are not white (:func:`heli_id.kinds.ss.fit.robust_errors`). With
``structure="per-output"`` every mode is seen by its reference output only (the other entries
of its column of C held at 0). Poles and static gains carry their errors by the delta method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from heli_id.solvers.jacobian import fd_jacobian
from heli_id.kinds.ss import sens
from heli_id.solvers.matfun import expm_small as expm, logm
from heli_id.kinds.ss import subspace as sub
from heli_id.solvers.lm import levenberg_marquardt


@dataclass(frozen=True, kw_only=True)
class Setup:
    n: int
    m: int
    l: int
    Ts: float
    continuous: bool = True
    pem: bool = False
    x0: bool = True
    offset: bool = False
    direct: bool = False          # D estimated (else D = 0: no feedthrough)
    stable: bool = True           # poles held in the closed left half plane (continuous)


@dataclass(kw_only=True)
class Model:
    """A, B, C, D (continuous or discrete per ``setup``), K (discrete; PEM), the initial
    states of the records, the output offset."""

    setup: Setup
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray | None = None
    x0: list[np.ndarray] = field(default_factory=list)
    offset: np.ndarray | None = None

    def discrete(self) -> sub.Discrete:
        if self.setup.continuous:
            Ad, Bd = zoh(self.A, self.B, self.setup.Ts)
            return sub.Discrete(Ad, Bd, self.C, self.D)
        return sub.Discrete(self.A, self.B, self.C, self.D)

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]]·T)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def d2c(Ad: np.ndarray, Bd: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The continuous A, B whose ZOH discretisation is (Ad, Bd): the matrix logarithm (its
    real part where a pole on the negative real axis has no real logarithm)."""
    n, m = Bd.shape
    M = np.eye(n + m)
    M[:n, :n], M[:n, n:] = Ad, Bd
    L = np.real(logm(M)) / T
    return L[:n, :n], L[:n, n:]


# ------------------------------------------------------------------ predictions
def predict(model: Model, records) -> list[np.ndarray]:
    """Simulated (OE) or one-step predicted (PEM) outputs of every record."""
    x0s = model.x0 or [None] * len(records)
    return [sens.simulate(model, u, y, x0) for (u, y), x0 in zip(records, x0s)]


def residuals(model: Model, records, weights: np.ndarray | None = None) -> np.ndarray:
    """y − ŷ of every record, each output times its weight (1/σ of its noise: outputs in
    different units or sizes count by their noise, as maximum likelihood has them)."""
    w = np.ones(model.setup.l) if weights is None else np.asarray(weights, float)
    return np.concatenate([((y - yh) * w).ravel()
                           for (_, y), yh in zip(records, predict(model, records))])


#: forward-difference steps (:func:`heli_id.solvers.jacobian.fd_jacobian`): √eps relative to
#: each parameter, or to 1e-3 near 0
FD_STEPS = {"rel": 1.5e-8, "floor": 1e-3, "zero_scale": 1e-3}


#: the refinement has settled when the Gauss-Newton step predicts a point this many standard
#: errors away at most: its predicted decrease ½‖JΔ‖² over the cost ½‖r‖² ≈ ½·rows·σ² is
#: z²/rows (Mahalanobis distance z of the step in the fit's own errors)
SETTLED_SE = 0.01
#: a refinement crawls when CRAWL_STEPS steps together lower SSR by less than that many σ²
#: (½SSR falls by under ½σ² a step, σ² ≈ SSR/rows): the record does not close the valley it
#: follows (a coupling whose C grows as its B shrinks, an offset that a slow mode's x0
#: cancels); the fit stops there as "crawling" rather than on its iteration limit
CRAWL_STEPS = 10


def minimise(unpack, theta0, records, weights, max_iter: int, lower=None, upper=None,
             crawl: bool = False):
    """Levenberg-Marquardt of the weighted residuals of ``unpack(θ)`` (an affine
    parameterisation) with the exact Jacobian of :func:`heli_id.kinds.ss.sens.residual_jacobian`,
    within [lower, upper]; ``crawl``: stop where it crawls (:data:`CRAWL_STEPS`), for the
    searches from subspace starts (a polish from a refined model runs to its optimum)."""
    b = sens.basis(unpack, theta0.size)

    def rr(th):
        with np.errstate(all="ignore"):
            r = residuals(unpack(th), records, weights)
        return r if np.all(np.isfinite(r)) else np.full_like(r, np.inf)

    def rj(th):
        with np.errstate(all="ignore"):
            r, J = sens.residual_jacobian(unpack(th), b, records, weights)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            return np.full_like(r, np.inf), np.full_like(J, np.nan)
        return r, J
    inf = np.full(theta0.size, np.inf)
    lo = -inf if lower is None else lower
    hi = inf if upper is None else upper
    rows = max(sum(y.size for _, y in records), 1)
    return levenberg_marquardt(rj, rr, np.clip(theta0, lo, hi), lo, hi, max_iter=max_iter,
                               ftol=min(1e-8, SETTLED_SE ** 2 / rows),
                               crawl=(CRAWL_STEPS, 1.0 / rows) if crawl else None,
                               land=True)


# ------------------------------------------------------------ full parameterisation
def pack_full(m: Model) -> np.ndarray:
    S = m.setup
    parts = [m.A.ravel(), m.B.ravel(), m.C.ravel()]
    if S.direct:
        parts.append(m.D.ravel())
    if S.pem:
        parts.append(m.K.ravel())
    if S.x0:
        parts += [x for x in m.x0]
    if S.offset:
        parts.append(m.offset)
    return np.concatenate(parts)


def unpack_full(S: Setup, th: np.ndarray, nrec: int) -> Model:
    n, m, l = S.n, S.m, S.l
    k = 0

    def take(size, shape):
        nonlocal k
        v = th[k:k + size].reshape(shape)
        k += size
        return v
    A, B, C = take(n * n, (n, n)), take(n * m, (n, m)), take(l * n, (l, n))
    D = take(l * m, (l, m)) if S.direct else np.zeros((l, m))
    K = take(n * l, (n, l)) if S.pem else None
    x0 = [take(n, (n,)) for _ in range(nrec)] if S.x0 else [np.zeros(n)] * nrec
    off = take(l, (l,)) if S.offset else np.zeros(l)
    return Model(setup=S, A=A, B=B, C=C, D=D, K=K, x0=x0, offset=off)


def start_model(S: Setup, records, start: sub.SubspaceModel) -> Model:
    """The subspace model in the setup's form (continuous by the matrix logarithm)."""
    A, B, C, D = start.sys
    if S.continuous:
        A, B = d2c(A, B, S.Ts)
    K = np.zeros((S.n, S.l)) if S.pem else None
    return Model(setup=S, A=A, B=B, C=C, D=D if S.direct else np.zeros_like(D), K=K,
                 x0=[np.asarray(x) for x in start.x0], offset=np.asarray(start.offset))


def refine_full(model: Model, records, max_iter: int = 200, weights=None,
                crawl: bool = False):
    """Output- or prediction-error refinement in the full parameterisation."""
    S, nrec = model.setup, len(records)

    def unpack(th):
        return unpack_full(S, th, nrec)
    res = minimise(unpack, pack_full(model), records, weights, max_iter, crawl=crawl)
    return unpack(res.x), res


def covariance_of(result_builder, names, units, values, residual, J, method):
    """The fit's white-noise covariance s²(JᵀJ)⁻¹ of the canonical parameters (the
    autocorrelation-consistent one replaces it in :func:`heli_id.kinds.ss.fit.robust_errors`
    when the residuals are not white)."""
    return result_builder(names, units, values, residual, J, method=method)


def _closure(A: np.ndarray, seed: np.ndarray, forward: bool) -> np.ndarray:
    """The states reached from ``seed`` along A's nonzero entries: forward, those an input
    at the seed drives (x_k → x_r where A[r, k] ≠ 0); backward, those the seed's states
    depend on (the states an output reading the seed sees)."""
    edge = (A != 0).T if forward else (A != 0)
    reach = seed.copy()
    while True:
        more = reach | edge[reach].any(axis=0)
        if (more == reach).all():
            return reach
        reach = more


def static_gain(model: Model) -> np.ndarray:
    """G(0) (continuous) or G(1) (discrete), per output and input over the modes that input
    drives and that output reads (so a stable output beside an integrating one keeps its
    finite gain); inf where those modes hold a pole at the origin (or z = 1)."""
    S = model.setup
    M = -model.A if S.continuous else np.eye(S.n) - model.A
    G = np.array(model.D, float, copy=True)
    for j in range(S.m):
        driven = _closure(model.A, model.B[:, j] != 0, forward=True)
        for i in range(S.l):
            k = driven & _closure(model.A, model.C[i] != 0, forward=False)
            if not k.any():
                continue
            Mk = M[np.ix_(k, k)]
            if np.linalg.cond(Mk) > 1e12:
                G[i, j] = np.inf
            else:
                G[i, j] += model.C[i, k] @ np.linalg.solve(Mk, model.B[k, j])
    return G


def gain_covariance(S: Setup, canon: Canonical, theta, cov, nrec: int) -> np.ndarray:
    """Standard errors of the static gains (delta method over the canonical parameters)."""
    full = static_gain(unpack_canonical(S, canon, theta, nrec)).ravel()
    ok = np.isfinite(full)               # an infinite gain has an infinite error
    out = np.full(full.size, np.inf)
    if not ok.any():
        return out.reshape(S.l, S.m)

    def g(th):
        return static_gain(unpack_canonical(S, canon, th, nrec)).ravel()[ok]
    g0 = full[ok]
    Jg = fd_jacobian(g, theta, g0, **FD_STEPS)
    with np.errstate(invalid="ignore"):
        v = np.einsum("ij,jk,ik->i", Jg, np.where(np.isfinite(cov), cov, 0.0), Jg)
    bad = ~np.all(np.isfinite(cov), axis=0)
    touched = (np.abs(Jg[:, bad]) > 0).any(axis=1) if bad.any() else np.zeros(g0.size, bool)
    v[touched] = np.inf
    out[ok] = np.sqrt(np.clip(v, 0, None))
    return out.reshape(S.l, S.m)


def continuous_poles(S: Setup, poles: list[dict]) -> list[dict]:
    """Discrete poles z as s = ln z / Ts with first-order errors (|dz/ds| = |z|·Ts)."""
    if S.continuous:
        return poles
    out = []
    for p in poles:
        z = complex(p["re"], p["im"])
        if z == 0:
            continue
        s = np.log(z) / S.Ts
        scale = 1.0 / (abs(z) * S.Ts)
        out.append({"re": float(s.real), "im": float(s.imag), "re_se": p["re_se"] * scale,
                    "im_se": p["im_se"] * scale})
    return out


def shift_inputs(u: np.ndarray, delays: Sequence[int]) -> np.ndarray:
    """u_j(k − d_j), held at its first value before the record (the rig at rest)."""
    out = u.copy()
    for j, d in enumerate(delays):
        if d > 0:
            out[d:, j] = u[:-d, j]
            out[:d, j] = u[0, j]
    return out


from heli_id.kinds.ss.canonical import (Canonical, canonical_names,  # noqa: E402
                                          canonical_stderr, fixed_c, pack_canonical,
                                          pole_errors, refine_canonical, stability_bounds,
                                          to_modal, unpack_canonical)

