"""State-space models by output error or prediction error, from a subspace start.

    continuous:  ẋ = A x + B u,   y = C x + D u + y₀     (input held between samples: the
                                                          exact ZOH discretisation at Ts)
    discrete:    x(k+1) = A x(k) + B u(k),  y(k) = C x(k) + D u(k) + y₀

**Output error** (``oe``, MATLAB ``ssest`` with ``DisturbanceModel='none'``) minimises the
simulation error from an estimated initial state per record. **Prediction error** (``pem``)
minimises the one-step prediction error of the innovations form x(k+1) = A_d x + B_d u + K e
with the discrete innovations gain K estimated beside A, B, C, D.

The start is the PO-MOESP model of :mod:`heli_id.kinds.ss.subspace`; it is refined in the full
parameterisation (every entry free, Levenberg–Marquardt of :mod:`heli_id.solvers.lm`: the
similarity transforms are directions the minimum-norm step does not move along), then brought
to a **canonical, identifiable form** and the optimum polished there: the real modal form, A
block diagonal with a real pole λ or a pair [[σ, ω], [−ω, σ]] per block, each mode's state
scaled so that its entries in one reference output row of C are 1 (a pair: [1, 0]). What is
left — the poles, B, the other entries of C, D, K, x₀, y₀ — is identifiable for a minimal model
with distinct poles, and its covariance is s²(JᵀJ)⁻¹ of that polished fit
(:func:`heli_id.solvers.result.build_result`), replaced by the Newey–West sandwich when the
residuals are not white (:func:`heli_id.kinds.ss.fit.robust_errors`). With
``structure="per-output"`` every mode is seen by its reference output only (the other entries
of its column of C held at 0). Static gains carry their errors by the delta method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.linalg import expm, logm

from heli_id.solvers.jacobian import fd_jacobian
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
    S = model.setup
    sysd = model.discrete()
    off = np.zeros(S.l) if model.offset is None else model.offset
    out = []
    for (u, y), x0 in zip(records, model.x0 or [None] * len(records)):
        if S.pem:
            K = model.K
            A, B, C, D = sysd
            pred = sub.Discrete(A - K @ C, np.hstack([B - K @ D, K]), C,
                                np.hstack([D, np.zeros((S.l, S.l))]))
            out.append(sub.simulate(pred, np.hstack([u, y - off]), x0) + off)
        else:
            out.append(sub.simulate(sysd, u, x0) + off)
    return out


def residuals(model: Model, records, weights: np.ndarray | None = None) -> np.ndarray:
    """y − ŷ of every record, each output times its weight (1/σ of its noise: outputs in
    different units or sizes count by their noise, as maximum likelihood has them)."""
    w = np.ones(model.setup.l) if weights is None else np.asarray(weights, float)
    return np.concatenate([((y - yh) * w).ravel()
                           for (_, y), yh in zip(records, predict(model, records))])


#: forward-difference steps (:func:`heli_id.solvers.jacobian.fd_jacobian`): √eps relative to
#: each parameter, or to 1e-3 near 0
FD_STEPS = {"rel": 1.5e-8, "floor": 1e-3, "zero_scale": 1e-3}


def _minimise(fun, theta0, max_iter: int, upper: np.ndarray | None = None):
    def rr(th):
        with np.errstate(all="ignore"):
            r = fun(th)
        return r if np.all(np.isfinite(r)) else np.full_like(r, np.inf)

    def rj(th):
        r = rr(th)
        return r, fd_jacobian(rr, th, r, **FD_STEPS) if np.all(np.isfinite(r)) else np.full((r.size, th.size), np.nan)
    inf = np.full(theta0.size, np.inf)
    hi = inf if upper is None else upper
    return levenberg_marquardt(rj, rr, np.minimum(theta0, hi), -inf, hi, max_iter=max_iter,
                               ftol=1e-10)


# ------------------------------------------------------------ full parameterisation
def _pack_full(m: Model) -> np.ndarray:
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


def _unpack_full(S: Setup, th: np.ndarray, nrec: int) -> Model:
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


def refine_full(model: Model, records, max_iter: int = 200, weights=None):
    """Output- or prediction-error refinement in the full parameterisation."""
    S, nrec = model.setup, len(records)

    def fun(th):
        return residuals(_unpack_full(S, th, nrec), records, weights)
    res = _minimise(fun, _pack_full(model), max_iter)
    return _unpack_full(S, res.x, nrec), res


# ---------------------------------------------------------------- canonical form
@dataclass(frozen=True)
class Canonical:
    """The real modal form's structure: per block its size (1 or 2) and reference output;
    ``own``: every mode seen by its reference output only (the per-output structure: the
    other outputs' entries of C held at 0)."""

    blocks: tuple[tuple[int, int], ...]
    own: bool = False


def to_modal(model: Model) -> tuple[Model, Canonical]:
    """The similar model in the real modal form, modes ordered by |pole| (slowest first),
    each scaled to its reference output (the row of C where the mode shows most)."""
    lam, V = np.linalg.eig(model.A)
    order = np.lexsort((lam.imag, np.abs(lam)))
    cols, blocks, used = [], [], set()
    for i in order:
        if i in used or lam[i].imag < -1e-12 * max(1.0, abs(lam[i])):
            continue                  # a pair's lower member comes with its upper one
        used.add(i)
        v = V[:, i]
        if abs(lam[i].imag) <= 1e-12 * max(1.0, abs(lam[i])):
            v = np.real(v)
            cv = model.C @ v
            r = int(np.argmax(np.abs(cv)))
            cols.append(v / cv[r])
            blocks.append((1, r))
        else:
            j = next(k for k in order if k not in used and abs(lam[k] - lam[i].conj()) <
                     1e-8 * max(1.0, abs(lam[i])))
            used.add(j)
            cv = model.C @ v
            r = int(np.argmax(np.abs(cv)))
            v = v / cv[r]
            cols += [np.real(v), np.imag(v)]
            blocks.append((2, r))
    T = np.column_stack(cols)
    Ti = np.linalg.inv(T)
    new = Model(setup=model.setup, A=Ti @ model.A @ T, B=Ti @ model.B, C=model.C @ T,
                D=model.D, K=None if model.K is None else Ti @ model.K,
                x0=[Ti @ x for x in model.x0], offset=model.offset)
    return new, Canonical(tuple(blocks))


def fixed_c(canon: Canonical, l: int, n: int) -> np.ndarray:
    """Mask of the entries of C the normalisation fixes (1, or 0 for a pair's second)."""
    fixed = np.zeros((l, n), bool)
    k = 0
    for size, r in canon.blocks:
        fixed[r if not canon.own else slice(None), k:k + size] = True
        k += size
    return fixed


def pack_canonical(model: Model, canon: Canonical) -> np.ndarray:
    S = model.setup
    poles, k = [], 0
    for size, _ in canon.blocks:
        if size == 1:
            poles.append(model.A[k, k])
        else:
            poles += [model.A[k, k], model.A[k, k + 1]]
        k += size
    free = ~fixed_c(canon, S.l, S.n)
    parts = [np.array(poles), model.B.ravel(), model.C[free]]
    if S.direct:
        parts.append(model.D.ravel())
    if S.pem:
        parts.append(model.K.ravel())
    if S.x0:
        parts += list(model.x0)
    if S.offset:
        parts.append(model.offset)
    return np.concatenate(parts)


def unpack_canonical(S: Setup, canon: Canonical, th: np.ndarray, nrec: int) -> Model:
    n, m, l = S.n, S.m, S.l
    A, k, q = np.zeros((n, n)), 0, 0
    for size, _ in canon.blocks:
        if size == 1:
            A[q, q] = th[k]
            k += 1
        else:
            s, w = th[k], th[k + 1]
            A[q:q + 2, q:q + 2] = [[s, w], [-w, s]]
            k += 2
        q += size
    B = th[k:k + n * m].reshape(n, m)
    k += n * m
    fixed = fixed_c(canon, l, n)
    C = np.zeros((l, n))
    q = 0
    for size, r in canon.blocks:
        C[r, q] = 1.0
        q += size
    nfree = int((~fixed).sum())
    C[~fixed] = th[k:k + nfree]
    k += nfree
    rest = _unpack_full(S, np.concatenate([np.zeros(n * n + n * m + l * n), th[k:]]), nrec)
    return Model(setup=S, A=A, B=B, C=C, D=rest.D, K=rest.K, x0=rest.x0, offset=rest.offset)


def canonical_names(S: Setup, canon: Canonical, nrec: int, inputs, outputs) -> list[str]:
    """``pole_x1`` (a real mode), ``sigma_x2``/``omega_x2`` (a pair), ``B_x1_u1``,
    ``C_y_x2``, ``D_y_u``, ``K_x1_y``, ``x0_x1`` (``x0_x1_r2``: record 2), ``offset_y``."""
    names, q = [], 0
    for size, _ in canon.blocks:
        names += [f"pole_x{q + 1}"] if size == 1 else [f"sigma_x{q + 1}", f"omega_x{q + 1}"]
        q += size
    names += [f"B_x{i + 1}_{u}" for i in range(S.n) for u in inputs]
    fixed = fixed_c(canon, S.l, S.n)
    names += [f"C_{y}_x{j + 1}" for a, y in enumerate(outputs) for j in range(S.n)
              if not fixed[a, j]]
    if S.direct:
        names += [f"D_{y}_{u}" for y in outputs for u in inputs]
    if S.pem:
        names += [f"K_x{i + 1}_{y}" for i in range(S.n) for y in outputs]
    if S.x0:
        names += [f"x0_x{i + 1}" + (f"_r{r + 1}" if nrec > 1 else "") for r in range(nrec)
                  for i in range(S.n)]
    if S.offset:
        names += [f"offset_{y}" for y in outputs]
    return names


def canonical_stderr(S: Setup, canon: Canonical, stderr: np.ndarray, nrec: int) -> Model:
    """The standard errors laid out as the matrices (0 where the form fixes an entry)."""
    A, k, q = np.zeros((S.n, S.n)), 0, 0
    for size, _ in canon.blocks:
        if size == 1:
            A[q, q] = stderr[k]
        else:
            A[q, q] = A[q + 1, q + 1] = stderr[k]
            A[q, q + 1] = A[q + 1, q] = stderr[k + 1]
        k += 1 if size == 1 else 2
        q += size
    B = stderr[k:k + S.n * S.m].reshape(S.n, S.m)
    k += S.n * S.m
    fixed = fixed_c(canon, S.l, S.n)
    C = np.zeros((S.l, S.n))
    C[~fixed] = stderr[k:k + int((~fixed).sum())]
    k += int((~fixed).sum())
    rest = _unpack_full(S, np.concatenate([np.zeros(S.n * S.n + S.n * S.m + S.l * S.n),
                                           stderr[k:]]), nrec)
    return Model(setup=S, A=A, B=B, C=C, D=rest.D, K=rest.K, x0=rest.x0, offset=rest.offset)


def refine_canonical(model: Model, records, max_iter: int = 100, weights=None,
                     own: bool = False):
    """The model in the modal form, polished there; (model, structure, LM result, residual
    function). ``own``: each mode kept to its reference output (:class:`Canonical`)."""
    modal, canon = to_modal(model)
    canon = Canonical(canon.blocks, own)
    S, nrec = model.setup, len(records)

    def fun(th):
        return residuals(unpack_canonical(S, canon, th, nrec), records, weights)
    theta = pack_canonical(modal, canon)
    hi = stability_bounds(S, canon, theta.size)
    if hi is not None:                 # an unstable start's poles reflected, not clipped
        k = np.flatnonzero(np.isfinite(hi))
        theta[k] = np.where(theta[k] > hi[k], (-theta[k] if S.continuous else 1 / theta[k]),
                            theta[k])
    res = _minimise(fun, theta, max_iter, hi)
    return unpack_canonical(S, canon, res.x, nrec), canon, res, fun


def stability_bounds(S: Setup, canon: Canonical, size: int) -> np.ndarray | None:
    """Upper bounds that keep a continuous model stable (every real pole and every pair's σ
    ≤ 0: integrators allowed), as a simulation-focused ``ssest`` does; a discrete model's
    real poles ≤ 1. None when ``S.stable`` is off."""
    if not S.stable:
        return None
    hi = np.full(size, np.inf)
    k = 0
    for n_, _ in canon.blocks:
        if S.continuous or n_ == 1:
            hi[k] = 0.0 if S.continuous else 1.0
        k += 1 if n_ == 1 else 2
    return hi


def covariance_of(result_builder, names, units, values, residual, J, method):
    """The fit's white-noise covariance s²(JᵀJ)⁻¹ of the canonical parameters (the
    autocorrelation-consistent one replaces it in :func:`heli_id.kinds.ss.fit.robust_errors`
    when the residuals are not white)."""
    return result_builder(names, units, values, residual, J, method=method)


def static_gain(model: Model) -> np.ndarray:
    """G(0) (continuous) or G(1) (discrete); inf where a pole is at the origin (or z = 1)."""
    S = model.setup
    M = -model.A if S.continuous else np.eye(S.n) - model.A
    if np.linalg.cond(M) > 1e12:
        return np.full((S.l, S.m), np.inf)
    return model.D + model.C @ np.linalg.solve(M, model.B)


def gain_covariance(S: Setup, canon: Canonical, theta, cov, nrec: int) -> np.ndarray:
    """Standard errors of the static gains (delta method over the canonical parameters)."""
    def g(th):
        return static_gain(unpack_canonical(S, canon, th, nrec)).ravel()
    g0 = g(theta)
    if not np.all(np.isfinite(g0)):
        return np.full((S.l, S.m), np.inf)
    Jg = fd_jacobian(g, theta, g0, **FD_STEPS)
    with np.errstate(invalid="ignore"):
        v = np.einsum("ij,jk,ik->i", Jg, np.where(np.isfinite(cov), cov, 0.0), Jg)
    bad = ~np.all(np.isfinite(cov), axis=0)
    touched = (np.abs(Jg[:, bad]) > 0).any(axis=1) if bad.any() else np.zeros(g0.size, bool)
    v[touched] = np.inf
    return np.sqrt(np.clip(v, 0, None)).reshape(S.l, S.m)


def pole_errors(S: Setup, canon: Canonical, model: Model, stderr) -> list[dict]:
    """Every pole with its standard errors (real and imaginary part), from the blocks."""
    out, k, q = [], 0, 0
    for size, _ in canon.blocks:
        if size == 1:
            out.append({"re": float(model.A[q, q]), "im": 0.0, "re_se": float(stderr[k]),
                        "im_se": 0.0})
        else:
            s, w = model.A[q, q], model.A[q, q + 1]
            for sign in (1, -1):
                out.append({"re": float(s), "im": float(sign * abs(w)),
                            "re_se": float(stderr[k]), "im_se": float(stderr[k + 1])})
        k += size
        q += size
    return out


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
