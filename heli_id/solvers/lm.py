"""Levenberg–Marquardt for the grey-box engine's single shooting, with simple bounds.

One Jacobian per accepted step, one residual (a plain simulation) per trial; Marquardt's
diagonal scaling (so the variables' scale does not matter), Nielsen's damping update; bounds
by an active set (a variable at its bound whose gradient points outward is held there) and
projection of the trial point. Converged when a step reduces the cost by less than ``ftol``
relatively, or when even the Gauss–Newton step predicts no more than that (an optimum whose
cost has reached round-off, where line searches only stall).

Every step comes from the singular value decomposition of the column-scaled Jacobian
J̃ = J·D⁻¹ (D the columns' norms, Marquardt's scaling): the damped step is
s̃ = −V·diag(σ/(σ² + μ))·Uᵀr, the Gauss–Newton step the same with μ = 0 and the singular
values below 1e-6·σ_max dropped (rank decided on the scaled matrix). JᵀJ is never formed, so
the conditioning is that of J, not its square (as in scipy's ``trf``; Moré 1978, Nocedal &
Wright §10.3). On a tall J the SVD is that of the R factor of [J̃ | r] (Householder QR), Uᵀr
read off its last column: the m × n factor U is never formed. One factorisation serves every
trial step of an iteration."""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from heli_id.solvers.jacobian import fd_jacobian

#: singular values of the column-scaled Jacobian below this fraction of the largest are a
#: rank deficiency for the Gauss–Newton step (σ² against 1e-12 on the normal equations)
RCOND = 1e-6


class LMResult(NamedTuple):
    x: np.ndarray
    iterations: int
    status: str          # "converged", "max_iter" or "stalled"
    residual: np.ndarray
    jacobian: np.ndarray


class ScaledSVD(NamedTuple):
    """The SVD of the free columns of J scaled by their norms, J[:, f]·diag(1/d) = U·S·Vᵀ,
    kept as what the steps use: S, Vᵀ and Uᵀb of the right-hand side b it was made for."""

    cols: np.ndarray     # the free columns' indices
    d: np.ndarray        # their norms (the scaling)
    s: np.ndarray
    Vt: np.ndarray
    ub: np.ndarray       # Uᵀb


def scaled_svd(J: np.ndarray, cols: np.ndarray, b: np.ndarray) -> ScaledSVD:
    """:class:`ScaledSVD` of ``J[:, cols]`` for the right-hand side ``b``; a zero column keeps
    a tiny positive norm. A tall J (twice as many rows as columns and more) goes through
    the R factor of [J·D⁻¹ | b] (Householder QR, as LAPACK's SVD itself starts on such a
    matrix): J·D⁻¹ = Q·R, R = U_R·S·Vᵀ, so Uᵀb = U_Rᵀ·(Qᵀb), the last column of that R,
    and the m × n matrix U is never formed (half the cost of the SVD on a long record)."""
    A = J[:, cols]
    d = np.linalg.norm(A, axis=0)
    d = np.where(d > 0, d, max(d.max(initial=0.0), 1.0) * 1e-6)
    m, n = A.shape
    if n and m >= 2 * (n + 1):
        R = np.linalg.qr(np.column_stack([A / d, b]), mode="r")
        Ur, s, Vt = np.linalg.svd(R[:n, :n], full_matrices=False)
        return ScaledSVD(cols, d, s, Vt, Ur.T @ R[:n, n])
    U, s, Vt = np.linalg.svd(A / d, full_matrices=False)
    return ScaledSVD(cols, d, s, Vt, U.T @ b)


def damped_solve(F: ScaledSVD, mu: float, sign: float = 1.0) -> np.ndarray:
    """argmin_s ‖J[:, f]·s − sign·b‖² + μ·‖D·s‖² (Marquardt's scaled damping), b the
    right-hand side F was made for, from the SVD."""
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(F.s > 0, F.s / (F.s ** 2 + mu), 0.0)
    return (F.Vt.T @ (w * (sign * F.ub))) / F.d


def gauss_newton_decrease(F: ScaledSVD) -> float:
    """The cost decrease ½‖P·r‖² the minimum-norm Gauss–Newton step predicts (P the
    projection onto the numerically independent columns' span; F made for r)."""
    keep = F.s > RCOND * F.s.max(initial=0.0)
    c = F.ub[keep]
    return 0.5 * float(c @ c)


def _step(J, r, mu, free, x, lower, upper, F: ScaledSVD | None = None, pressed=None):
    """The damped step on the free variables; a variable it would carry across a bound is
    moved halfway to the bound (onto it when already close, or when the previous step
    pressed it against that bound too: ``pressed``, with ``levenberg_marquardt(land=True)``)
    and held there, and the rest re-solved, until none crosses. Halfway: one wild early step
    must not pin a parameter to its bound, where the gradient may then hold it; onto it the
    second time: an optimum on the bound (an integrator, a stability limit) is reached in two
    steps, not approached by halves (forty iterations to 1e-12 of a bound at 0). ``F``: the
    SVD of J's free columns made for r, when the caller has it (the same for every trial step
    of one iteration: on a tall J it costs far more than the step). Returns the step and the
    variables it pressed against a bound."""
    s = np.zeros(J.shape[1])
    free = free.copy()
    hit = np.zeros(J.shape[1], bool)
    for _ in range(J.shape[1] + 1):
        f = np.flatnonzero(free)
        if not f.size:
            break
        held = np.flatnonzero(~free)
        if F is not None and np.array_equal(F.cols, f) and not np.any(s[held]):
            s[f] = damped_solve(F, mu, -1.0)          # the right-hand side is −r
        else:
            s[f] = damped_solve(scaled_svd(J, f, r + J[:, held] @ s[held]), mu, -1.0)
        t = x + s
        cross = free & ((t < lower) | (t > upper))
        if not cross.any():
            break
        to = np.clip(t[cross], lower[cross], upper[cross]) - x[cross]
        close = np.abs(to) <= 1e-3 * np.maximum(np.abs(x[cross]), 1e-12)
        if pressed is not None:
            close |= pressed[cross]
        s[cross] = np.where(close, to, 0.5 * to)
        hit |= cross
        free &= ~cross
    return s, hit


def levenberg_marquardt(rj: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                        rr: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
                        lower: np.ndarray, upper: np.ndarray, *, max_iter: int = 200,
                        ftol: float = 1e-10, mu0: float = 1e-3,
                        crawl: tuple[int, float] | None = None,
                        land: bool = False) -> LMResult:
    """Minimise ½‖r(x)‖² with ``rj(x) -> (r, J)`` and ``rr(x) -> r`` within [lower, upper].
    ``crawl = (w, f)``: stop with status "crawling" when the last w accepted steps together
    lowered the cost by less than w·f of it (a valley the data do not close: the optimum
    lies far along it, or at infinity). ``land``: a variable pressed against a bound by two
    steps in a row is put on it (:func:`_step`), for problems whose bounds are limits an
    optimum may sit on (a state-space fit's integrator); off, every crossing goes halfway
    (a multiple-shooting start's wild steps must not pin a parameter)."""
    x = np.clip(np.asarray(x0, float), lower, upper)
    r, J = rj(x)
    if x.size == 0:
        return LMResult(x, 0, "converged", r, J)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        return LMResult(x, 0, "stalled", r, J)
    c = 0.5 * r @ r
    mu, nu, slow = mu0, 2.0, 0
    pressed = np.zeros(x.size, bool)
    history = [c]
    for it in range(1, max_iter + 1):
        with np.errstate(over="ignore", invalid="ignore"):
            g = J.T @ r
        if not np.all(np.isfinite(g)):
            return LMResult(x, it, "stalled", r, J)        # overflowed: no step to take
        span = np.maximum(np.abs(x), 1.0) * 1e-12
        free = ~(((x <= lower + span) & (g > 0)) | ((x >= upper - span) & (g < 0)))
        if not free.any():
            return LMResult(x, it, "converged", r, J)
        F = scaled_svd(J, np.flatnonzero(free), r)   # one factorisation per iteration
        if gauss_newton_decrease(F) <= ftol * c:
            return LMResult(x, it, "converged", r, J)
        while True:
            s, hit = _step(J, r, mu, free, x, lower, upper, F, pressed)
            s = np.clip(x + s, lower, upper) - x
            with np.errstate(all="ignore"):
                rt = rr(x + s)
                ct = 0.5 * rt @ rt if np.all(np.isfinite(rt)) else np.inf
            Js = J @ s
            pred = -(g @ s + 0.5 * Js @ Js)
            rho = (c - ct) / pred if pred > 0 else -1.0
            if rho > 0 and np.isfinite(ct):
                mu *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
                nu = 2.0
                break
            mu *= nu
            nu *= 2
            if mu > 1e16:
                return LMResult(x, it, "stalled", r, J)
        x = x + s
        pressed = hit if land else pressed
        r, J = rj(x)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            return LMResult(x, it, "stalled", r, J)
        c_new = 0.5 * r @ r
        # settled: a (nearly) Gauss-Newton step, or three steps in a row, gaining nothing
        slow = slow + 1 if c - c_new <= ftol * c_new else 0
        c = c_new
        if slow and (mu < 1.0 or slow >= 3):
            return LMResult(x, it, "converged", r, J)
        history.append(c)
        if crawl is not None and len(history) > crawl[0] and (
                history[-crawl[0] - 1] - c < crawl[0] * crawl[1] * c):
            return LMResult(x, it, "crawling", r, J)
    return LMResult(x, max_iter, "max_iter", r, J)


class Search(NamedTuple):
    x: np.ndarray
    cost: float          # ½‖r‖²
    nfev: int


def least_squares_fd(fun, x0, *, rel: float, ftol: float, max_nfev: int, central: bool = False,
                     lower=None, upper=None) -> Search:
    """½‖fun(x)‖² by :func:`levenberg_marquardt` with a finite-difference
    Jacobian (steps rel·|x_j|, rel where x_j = 0, as MINPACK takes them; central differences
    on request), within [lower, upper]; stops after about ``max_nfev`` residuals."""
    x0 = np.asarray(x0, float)
    lo = np.full(x0.size, -np.inf) if lower is None else np.asarray(lower, float)
    hi = np.full(x0.size, np.inf) if upper is None else np.asarray(upper, float)
    count = [0]

    def rr(x):
        count[0] += 1
        return fun(x)

    def rj(x):
        r = rr(x)
        return r, fd_jacobian(rr, x, r, rel=rel, central=central, lower=lo, upper=hi)

    per_iter = 2 + x0.size * (2 if central else 1)
    out = levenberg_marquardt(rj, rr, x0, lo, hi, max_iter=max(1, max_nfev // per_iter),
                              ftol=ftol)
    return Search(out.x, float(0.5 * out.residual @ out.residual), count[0])
