"""Levenberg–Marquardt for the grey-box engine's single shooting, with simple bounds.

One Jacobian per accepted step, one residual (a plain simulation) per trial; Marquardt's
diagonal scaling (so the variables' scale does not matter), Nielsen's damping update; bounds
by an active set (a variable at its bound whose gradient points outward is held there) and
projection of the trial point. Converged when a step reduces the cost by less than ``ftol``
relatively, or when even the Gauss–Newton step predicts no more than that (an optimum whose
cost has reached round-off, where line searches only stall)."""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np


class LMResult(NamedTuple):
    x: np.ndarray
    iterations: int
    status: str          # "converged", "max_iter" or "stalled"
    residual: np.ndarray
    jacobian: np.ndarray


def _solve(A, b):
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, b, rcond=None)[0]


def _step(H, g, d, mu, free, x, lower, upper):
    """The damped step on the free variables; a variable it would carry across a bound is
    moved halfway to the bound (onto it when already close) and held there, and the rest
    re-solved, until none crosses. Halfway: one wild early step must not pin a parameter to
    its bound, where the gradient may then hold it."""
    s = np.zeros_like(g)
    free = free.copy()
    for _ in range(g.size + 1):
        f = np.flatnonzero(free)
        if not f.size:
            break
        held = np.flatnonzero(~free)
        A = H[np.ix_(f, f)] + mu * np.diag(d[f])
        s[f] = _solve(A, -(g[f] + H[np.ix_(f, held)] @ s[held]))
        t = x + s
        cross = free & ((t < lower) | (t > upper))
        if not cross.any():
            break
        to = np.clip(t[cross], lower[cross], upper[cross]) - x[cross]
        close = np.abs(to) <= 1e-3 * np.maximum(np.abs(x[cross]), 1e-12)
        s[cross] = np.where(close, to, 0.5 * to)
        free &= ~cross
    return s


def levenberg_marquardt(rj: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                        rr: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
                        lower: np.ndarray, upper: np.ndarray, *, max_iter: int = 200,
                        ftol: float = 1e-10, mu0: float = 1e-3) -> LMResult:
    """Minimise ½‖r(x)‖² with ``rj(x) -> (r, J)`` and ``rr(x) -> r`` within [lower, upper]."""
    x = np.clip(np.asarray(x0, float), lower, upper)
    r, J = rj(x)
    if x.size == 0:
        return LMResult(x, 0, "converged", r, J)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        return LMResult(x, 0, "stalled", r, J)
    c = 0.5 * r @ r
    mu, nu, slow = mu0, 2.0, 0
    for it in range(1, max_iter + 1):
        with np.errstate(over="ignore", invalid="ignore"):
            g, H = J.T @ r, J.T @ J
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(g))):
            return LMResult(x, it, "stalled", r, J)        # overflowed: no step to take
        d = np.diag(H).copy()
        d[d <= 0] = max(d.max(), 1.0) * 1e-12
        span = np.maximum(np.abs(x), 1.0) * 1e-12
        free = ~(((x <= lower + span) & (g > 0)) | ((x >= upper - span) & (g < 0)))
        if not free.any():
            return LMResult(x, it, "converged", r, J)
        gn = np.zeros_like(g)          # the minimum-norm Gauss-Newton step
        gn[free] = np.linalg.lstsq(H[np.ix_(free, free)], -g[free], rcond=1e-12)[0]
        if -(g @ gn + 0.5 * gn @ H @ gn) <= ftol * c:
            return LMResult(x, it, "converged", r, J)
        while True:
            s = np.clip(x + _step(H, g, d, mu, free, x, lower, upper), lower, upper) - x
            with np.errstate(all="ignore"):
                rt = rr(x + s)
                ct = 0.5 * rt @ rt if np.all(np.isfinite(rt)) else np.inf
            pred = -(g @ s + 0.5 * s @ H @ s)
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
        r, J = rj(x)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            return LMResult(x, it, "stalled", r, J)
        c_new = 0.5 * r @ r
        # settled: a (nearly) Gauss-Newton step, or three steps in a row, gaining nothing
        slow = slow + 1 if c - c_new <= ftol * c_new else 0
        c = c_new
        if slow and (mu < 1.0 or slow >= 3):
            return LMResult(x, it, "converged", r, J)
    return LMResult(x, max_iter, "max_iter", r, J)


def fd_jacobian(rr, x, r, rel: float, central: bool, lower, upper) -> np.ndarray:
    """∂r/∂x by forward (or central) differences, steps rel·|x_j| (rel where x_j = 0, as
    MINPACK takes them), kept within [lower, upper]."""
    J = np.empty((r.size, x.size))
    for j in range(x.size):
        h = rel * (abs(x[j]) if x[j] != 0 else 1.0)
        e = np.zeros(x.size)
        up = min(x[j] + h, upper[j]) - x[j]
        if central:
            dn = x[j] - max(x[j] - h, lower[j])
            e[j] = 1.0
            J[:, j] = (rr(x + up * e) - rr(x - dn * e)) / (up + dn)
        else:
            e[j] = up if up > 0 else -h
            J[:, j] = (rr(x + e) - r) / e[j]
    return J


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
        return r, fd_jacobian(rr, x, r, rel, central, lo, hi)

    per_iter = 2 + x0.size * (2 if central else 1)
    out = levenberg_marquardt(rj, rr, x0, lo, hi, max_iter=max(1, max_nfev // per_iter),
                              ftol=ftol)
    return Search(out.x, float(0.5 * out.residual @ out.residual), count[0])
