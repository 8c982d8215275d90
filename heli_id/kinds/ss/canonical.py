"""The canonical, identifiable form of a state-space model: block-diagonal A, one block per
real pole or per pair of poles, each block seen through one reference output.

    a real pole λ:   A_b = [λ],                      C_r,b = 1
    a pair:          A_b = [[0, 1], [−a0, −a1]],     C_r,b = [1, 0]

A pair's block is the observer companion form of its characteristic polynomial s² + a1·s + a0
(z² + a1·z + a0 in discrete time): its first state is the mode's part of the reference output
r, its second that part's rate. A complex pair and two real poles of one reference output
both take this block, so that the refinement carries two real poles into a damped
oscillation and back, as the modal form [[σ, ω], [−ω, σ]] cannot; and a double or near-double
pole (an integrator behind a slow lag, two integrators) keeps B and x0 of the size of the
signals, where the modal form's nearly parallel eigenvectors make them cancel at ±10⁵. Each
block's invariant subspace comes from the null space of its polynomial in A (robust at a
double pole, where eigenvectors are not). The poles and their errors follow from a0, a1 by
the delta method. What is left — a0, a1, the real poles, B, the other outputs' entries of C,
D, K, x0, y0 — is identifiable for a minimal model whose blocks share no pole.

Bounds (``stable``): a real pole ≤ 0 and a0, a1 ≥ 0 (continuous: the closed left half
plane, integrators allowed, as a simulation-focused ``ssest``); discrete: a real pole ≤ 1,
|a0| ≤ 1 (the pair's |z|² ≤ 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.kinds.ss import Model, Setup, unpack_full, minimise


@dataclass(frozen=True)
class Canonical:
    """The form's structure: per block its size (1 or 2) and reference output; ``own``:
    every mode seen by its reference output only (the per-output structure: the other
    outputs' entries of C held at 0)."""

    blocks: tuple[tuple[int, int], ...]
    own: bool = False


def _modes(model: Model):
    """[(eigenvalues of a block, reference output)], slowest first: a complex pair is one
    block; real poles of one reference output are paired, slowest with the next."""
    lam, V = np.linalg.eig(model.A)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam), initial=0.0)))
    pairs, real = [], {}
    for i in np.argsort(np.abs(lam), kind="stable"):
        r = int(np.argmax(np.abs(model.C @ V[:, i]) / np.maximum(
            np.linalg.norm(model.C, axis=1), 1e-300)))
        if abs(lam[i].imag) <= tol:
            real.setdefault(r, []).append(float(lam[i].real))
        elif lam[i].imag > 0:
            pairs.append(([lam[i], lam[i].conjugate()], r))
    for r, vals in real.items():
        vals.sort(key=abs)
        for k in range(0, len(vals) - 1, 2):
            pairs.append((vals[k:k + 2], r))
        if len(vals) % 2:
            pairs.append((vals[-1:], r))
    pairs.sort(key=lambda b: float(np.min(np.abs(b[0]))))
    return pairs


def _subspace(A: np.ndarray, vals) -> np.ndarray:
    """An orthonormal basis of the invariant subspace of the eigenvalues ``vals``: the null
    space of their real polynomial in A ((A − λ₁)(A − λ₂), A² − 2σA + |λ|², or A − λ)."""
    n = A.shape[0]
    I = np.eye(n)
    if len(vals) == 2 and abs(np.imag(vals[0])) > 0:
        P = A @ A - 2 * np.real(vals[0]) * A + abs(vals[0]) ** 2 * I
    else:
        P = I
        for v in vals:
            P = P @ (A - float(np.real(v)) * I)
    return np.linalg.svd(P)[2][-len(vals):].T


def to_modal(model: Model) -> tuple[Model, Canonical]:
    """The similar model in the canonical form (module docstring)."""
    modes = _modes(model)
    Q = np.column_stack([_subspace(model.A, v) for v, _ in modes])
    Ab = np.linalg.solve(Q, model.A @ Q)
    Cb = model.C @ Q
    cols, blocks, q = [], [], 0
    for vals, r in modes:
        k = len(vals)
        Aq, c = Ab[q:q + k, q:q + k], Cb[r, q:q + k]
        if k == 1:
            cols.append(Q[:, q:q + 1] / c[0])
            blocks.append((1, r))
        else:
            O = np.vstack([c, c @ Aq])
            if np.linalg.cond(O) > 1e12:
                raise np.linalg.LinAlgError("a pair of poles is not seen by one output")
            cols.append(Q[:, q:q + 2] @ np.linalg.inv(O))
            blocks.append((2, r))
        q += k
    T = np.hstack(cols)
    Ti = np.linalg.inv(T)
    canon = Canonical(tuple(blocks))
    A = _block_a(Ti @ model.A @ T, canon)
    new = Model(setup=model.setup, A=A, B=Ti @ model.B, C=model.C @ T, D=model.D,
                K=None if model.K is None else Ti @ model.K, x0=[Ti @ x for x in model.x0],
                offset=model.offset)
    return new, canon


def _block_a(A: np.ndarray, canon: Canonical) -> np.ndarray:
    """A's blocks as the form has them (the rounding outside them dropped)."""
    out, q = np.zeros_like(A), 0
    for size, _ in canon.blocks:
        if size == 1:
            out[q, q] = A[q, q]
        else:
            out[q, q + 1] = 1.0
            out[q + 1, q:q + 2] = A[q + 1, q:q + 2]
        q += size
    return out


def fixed_c(canon: Canonical, l: int, n: int) -> np.ndarray:
    """Mask of the entries of C the form fixes (1, or 0 for a pair's second)."""
    fixed = np.zeros((l, n), bool)
    k = 0
    for size, r in canon.blocks:
        fixed[r if not canon.own else slice(None), k:k + size] = True
        k += size
    return fixed


def _poles_part(model: Model, canon: Canonical) -> list[float]:
    out, q = [], 0
    for size, _ in canon.blocks:
        out += [model.A[q, q]] if size == 1 else [-model.A[q + 1, q], -model.A[q + 1, q + 1]]
        q += size
    return out


def pack_canonical(model: Model, canon: Canonical) -> np.ndarray:
    S = model.setup
    free = ~fixed_c(canon, S.l, S.n)
    parts = [np.array(_poles_part(model, canon)), model.B.ravel(), model.C[free]]
    if S.direct:
        parts.append(model.D.ravel())
    if S.pem:
        parts.append(model.K.ravel())
    if S.x0:
        parts += list(model.x0)
    if S.offset:
        parts.append(model.offset)
    return np.concatenate(parts)


def _block_values(canon: Canonical, n: int, th: np.ndarray):
    """A of the form from its leading parameters, and how many it took."""
    A, k, q = np.zeros((n, n)), 0, 0
    for size, _ in canon.blocks:
        if size == 1:
            A[q, q] = th[k]
        else:
            A[q, q + 1] = 1.0
            A[q + 1, q], A[q + 1, q + 1] = -th[k], -th[k + 1]
        k += size
        q += size
    return A, k


def unpack_canonical(S: Setup, canon: Canonical, th: np.ndarray, nrec: int) -> Model:
    n, m, l = S.n, S.m, S.l
    A, k = _block_values(canon, n, th)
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
    rest = unpack_full(S, np.concatenate([np.zeros(n * n + n * m + l * n), th[k:]]), nrec)
    return Model(setup=S, A=A, B=B, C=C, D=rest.D, K=rest.K, x0=rest.x0, offset=rest.offset)


def canonical_names(S: Setup, canon: Canonical, nrec: int, inputs, outputs) -> list[str]:
    """``pole_x1`` (a real pole), ``a0_x2``/``a1_x2`` (a pair: s² + a1·s + a0),
    ``B_x1_u1``, ``C_y_x2``, ``D_y_u``, ``K_x1_y``, ``x0_x1`` (``x0_x1_r2``: record 2),
    ``offset_y``."""
    names, q = [], 0
    for size, _ in canon.blocks:
        names += [f"pole_x{q + 1}"] if size == 1 else [f"a0_x{q + 1}", f"a1_x{q + 1}"]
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
            A[q + 1, q], A[q + 1, q + 1] = stderr[k], stderr[k + 1]
        k += size
        q += size
    m = unpack_canonical(S, canon, np.concatenate([np.zeros(k), stderr[k:]]), nrec)
    C = np.where(fixed_c(canon, S.l, S.n), 0.0, m.C)
    return Model(setup=S, A=A, B=m.B, C=C, D=m.D, K=m.K, x0=m.x0, offset=m.offset)


def _reflect(S: Setup, canon: Canonical, theta: np.ndarray) -> np.ndarray:
    """An unstable start's poles reflected into the stable region (not clipped onto it)."""
    th, k = theta.copy(), 0
    for size, _ in canon.blocks:
        if size == 1:
            if S.continuous and th[k] > 0:
                th[k] = -th[k]
            elif not S.continuous and abs(th[k]) > 1:
                th[k] = 1 / th[k]
        else:
            z = np.roots([1.0, th[k + 1], th[k]])
            z = (np.where(z.real > 0, -z.conj(), z) if S.continuous
                 else np.where(np.abs(z) > 1, 1 / z.conj(), z))
            th[k + 1], th[k] = float(-np.real(z.sum())), float(np.real(z.prod()))
        k += size
    return th


def stability_bounds(S: Setup, canon: Canonical, size: int):
    """(lower, upper) of the parameters: the module docstring's bounds; None, None when
    ``S.stable`` is off."""
    if not S.stable:
        return None, None
    lo, hi = np.full(size, -np.inf), np.full(size, np.inf)
    k = 0
    for n_, _ in canon.blocks:
        if n_ == 1:
            hi[k] = 0.0 if S.continuous else 1.0
        elif S.continuous:
            lo[k] = lo[k + 1] = 0.0
        else:
            lo[k], hi[k] = -1.0, 1.0
        k += n_
    return lo, hi


def refine_canonical(model: Model, records, max_iter: int = 100, weights=None,
                     own: bool = False, crawl: bool = False, canon: Canonical | None = None):
    """The model in the canonical form, polished there; (model, structure, LM result).
    ``own``: each mode kept to its reference output (:class:`Canonical`); ``crawl``: see
    :func:`heli_id.kinds.ss.minimise`; ``canon``: the form ``model`` is in already (a
    refined model, or one made from it): its blocks kept as they are, where a second
    :func:`to_modal` could pair its poles otherwise, or fail on a pole two blocks share."""
    if canon is None:
        modal, canon = to_modal(model)
    else:
        modal = model
    canon = Canonical(canon.blocks, own)
    S, nrec = model.setup, len(records)

    def unpack(th):
        return unpack_canonical(S, canon, th, nrec)
    theta = pack_canonical(modal, canon)
    lo, hi = stability_bounds(S, canon, theta.size)
    if hi is not None:
        theta = _reflect(S, canon, theta)
    snap = S.continuous and S.stable
    if snap:
        theta = _snap(S, canon, theta, records)[0]
    res = minimise(unpack, theta, records, weights, max_iter, lo, hi, crawl)
    if res.status != "converged" and snap:
        res = _integrators_snapped(res, unpack, S, canon, records, weights, max_iter, lo, hi,
                                   crawl)
    return unpack(res.x), canon, res


#: a mode slower than this fraction of one per record length is an integrator to the record
SNAP = 0.05


def _snap(S: Setup, canon: Canonical, theta: np.ndarray, records):
    """θ with every mode slower than SNAP per record length on the bound at 0 (a start or a
    creeping point: the refinement leaves the bound where the gradient asks it to), and
    whether one moved; a pair whose roots are both that slow becomes two integrators."""
    T = max(u.shape[0] for u, _ in records) * S.Ts
    th, k, moved = np.array(theta, float), 0, False
    for size, _ in canon.blocks:
        if size == 1 and 0 < -th[k] * T < SNAP:
            th[k], moved = 0.0, True
        elif size == 2 and th[k] > 0:
            slow = np.sort(np.abs(np.roots([1.0, th[k + 1], th[k]]))) * T < SNAP
            if slow[0]:                   # one root (a pair's both) at 0: a0, then a1
                th[k], moved = 0.0, True
            if slow[1] and th[k + 1] > 0:
                th[k + 1] = 0.0
        k += size
    return th, moved


def _integrators_snapped(res, unpack, S: Setup, canon: Canonical, records, weights,
                         max_iter: int, lo, hi, crawl: bool):
    """A refinement that ends short of converging while a mode creeps towards the origin
    (a real pole, or a pair's slower root, slower than SNAP per record length): over
    the record that mode is an integrator whose x0 and the output offset (or a slow x0 and
    its decay) trade along a valley the data close only at infinity. The mode is put on the
    bound at 0 (an integrator, in the stable form's closed half plane) and the refinement run
    from there; kept when it costs no more than one σ² beyond the creeping point (the
    record cannot tell them apart), else the creeping point stays."""
    th, moved = _snap(S, canon, res.x, records)
    if not moved:
        return res
    again = minimise(unpack, th, records, weights, max_iter, lo, hi, crawl)
    c0, c1 = (float(r.residual @ r.residual) for r in (res, again))
    rows = max(res.residual.size, 1)
    return again if np.isfinite(c1) and c1 <= c0 * (1 + 1.0 / rows) else res


def pole_errors(S: Setup, canon: Canonical, model: Model, cov: np.ndarray) -> list[dict]:
    """Every pole with its standard errors (real and imaginary part) by the delta method
    over a pair's (a0, a1), a real pole's own."""
    out, k, q = [], 0, 0
    cov = np.asarray(cov, float)
    for size, _ in canon.blocks:
        if size == 1:
            out.append({"re": float(model.A[q, q]), "im": 0.0,
                        "re_se": float(np.sqrt(max(cov[k, k], 0.0))), "im_se": 0.0})
        else:
            out += _pair_errors(-model.A[q + 1, q], -model.A[q + 1, q + 1],
                                cov[k:k + 2, k:k + 2])
        k += size
        q += size
    return out


def _pair_errors(a0: float, a1: float, V: np.ndarray) -> list[dict]:
    """The roots of s² + a1·s + a0 and their errors from the covariance V of (a0, a1)."""
    D = a1 * a1 - 4 * a0
    finite = bool(np.all(np.isfinite(V)))

    def se(g):
        v = float(g @ V @ g) if finite and np.all(np.isfinite(g)) else np.inf
        return float(np.sqrt(v)) if v >= 0 else float("inf")
    if D < 0:
        w = 0.5 * np.sqrt(-D)
        re_se = se(np.array([0.0, -0.5]))
        im_se = se(np.array([1 / (2 * w), -a1 / (4 * w)]))
        return [{"re": -a1 / 2, "im": s * w, "re_se": re_se, "im_se": im_se} for s in (1, -1)]
    r = np.sqrt(D)
    out = []
    for s in (1, -1):
        g = (np.array([-s / r, 0.5 * (-1 + s * a1 / r)]) if r > 0
             else np.array([np.inf, np.inf]))
        out.append({"re": float((-a1 + s * r) / 2), "im": 0.0, "re_se": se(g), "im_se": 0.0})
    return out
