"""Nonlinear least squares on the project's Levenberg-Marquardt (:mod:`heli_id.solvers.lm`).

Marquardt's diagonal scaling and Nielsen's damping; bounds that keep physical parameters
positive held by an active set. Not scipy's ``least_squares``: ``import scipy.optimize`` alone
takes 1.2–1.8 s with scipy 1.17, more than the fits that call this (the damped-sinusoid start of
body-dynamics, the static curves) spend on their numbers. The Jacobian is the caller's, or a complex-step
derivative (exact to rounding for analytic residuals: J_j = Im r(θ + i·h·e_j)/h), or finite
differences. Starting values come from the data (the caller's estimate); when that first
solution is poor a deterministic multi-start (an unscrambled Halton design around it, in
log scale for positive parameters) is tried and the best solution kept.

Ref.: Moré, "The Levenberg-Marquardt algorithm: implementation and theory" (1978);
Squire & Trapp, "Using complex variables to estimate derivatives of real functions" (1998).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, NamedTuple, Sequence

import numpy as np

from heli_id.errors import FitError
from heli_id.solvers.result import FitResult, build_result

Residual = Callable[[np.ndarray], np.ndarray]
MU0 = 1.0       # the first damping, × diag(JᵀJ): cautious first steps, as MINPACK's bound


def complex_step_jacobian(fun: Residual, h: float = 1e-20) -> Callable[[np.ndarray], np.ndarray]:
    def jac(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        cols = []
        for j in range(x.size):
            xc = x.astype(complex)
            xc[j] += 1j * h
            cols.append(np.imag(fun(xc)) / h)
        return np.column_stack(cols)
    return jac


def _primes(n: int) -> list[int]:
    out, k = [], 2
    while len(out) < n:
        if all(k % q for q in out):
            out.append(k)
        k += 1
    return out


def halton(d: int, n: int) -> np.ndarray:
    """The first n points of the unscrambled Halton sequence in d dimensions (radical
    inverses of 0, 1, 2, … in the first d prime bases; Halton 1960)."""
    out = np.empty((n, d))
    for j, b in enumerate(_primes(d)):
        for i in range(n):
            f, r, k = 1.0, 0.0, i
            while k > 0:
                f /= b
                r += f * (k % b)
                k //= b
            out[i, j] = r
    return out


def deterministic_starts(x0: Sequence[float], n: int, *, lower=None, upper=None,
                         spread: float = 10.0) -> list[np.ndarray]:
    """``n`` starting points around ``x0``: an unscrambled Halton design, in log scale
    (factor 1/spread to spread) for positive entries, ±spread·|x| otherwise, clipped to the
    bounds. Deterministic: the same inputs give the same starts."""
    x0 = np.asarray(x0, float)
    p = x0.size
    lo = np.full(p, -np.inf) if lower is None else np.asarray(lower, float)
    hi = np.full(p, np.inf) if upper is None else np.asarray(upper, float)
    if n <= 0:
        return []
    u = halton(p, n + 1)[1:]
    pos = x0 > 0
    scale = np.where(x0 != 0, np.abs(x0), 1.0)
    bounded = np.isfinite(lo).any() or np.isfinite(hi).any()
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    out = []
    for row in u:
        x = np.where(pos, x0 * spread ** (2 * row - 1), x0 + spread * scale * (2 * row - 1))
        out.append(np.clip(x, lo + 1e-9 * span, hi - 1e-9 * span) if bounded else x)
    return out


class _Solution(NamedTuple):
    x: np.ndarray
    fun: np.ndarray
    jac: np.ndarray
    success: bool
    message: str
    nfev: int


def _converged(res) -> bool:
    """Converged, or stopped at the rounding floor: the Gauss-Newton step from the last
    point would gain less than 1e-10 of the cost or move x by less than 1e-8 of itself (steps
    only stall there; MINPACK calls it its tolerance reached)."""
    if res.status == "converged":
        return True
    r, J = res.residual, res.jacobian
    if res.status != "stalled" or not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        return False
    if not J.size:
        return True
    step = np.linalg.lstsq(J, r, rcond=None)[0]
    gain = float(np.sum((J @ step) ** 2))
    return (gain <= 1e-10 * float(r @ r)
            or np.linalg.norm(step) <= 1e-8 * max(np.linalg.norm(res.x), 1e-300))


def _gauss_newton_polish(rj, rr, res, lo, hi, steps: int = 6):
    """Full Gauss-Newton steps (least squares on J itself, not JᵀJ) from LM's end while they
    do not raise the cost: LM stops on the cost's relative gain, which in a flat valley (NIST's
    ENSO) leaves x short by 1e-6 relative at a gain of 1e-14; MINPACK's step tolerance goes on."""
    from heli_id.solvers.lm import LMResult

    x, r, J = res.x, res.residual, res.jacobian
    c = float(r @ r)
    for _ in range(steps):
        if not J.size or not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            break
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        xt = np.clip(x + step, lo, hi)
        if np.max(np.abs(xt - x) / np.maximum(np.abs(x), 1e-300)) <= 1e-15:
            break
        rt = rr(xt)
        ct = float(rt @ rt) if np.all(np.isfinite(rt)) else np.inf
        if not ct <= c * (1 + 4e-16 * np.sqrt(r.size)):
            break
        rn, Jn = rj(xt)
        if not (np.all(np.isfinite(rn)) and np.all(np.isfinite(Jn))):
            break
        x, r, J = xt, rn, Jn
        c = float(r @ r)
    return LMResult(x, res.iterations, res.status, r, J)


def _solve(fun, x0, jac, bounds, x_scale, tol, max_nfev) -> tuple[_Solution, str]:
    """The project's Levenberg-Marquardt (:mod:`heli_id.solvers.lm`: Marquardt's diagonal
    scaling, bounds by an active set) on x/x_scale; the Jacobian the caller's, complex-step or
    finite differences."""
    from heli_id.solvers.lm import levenberg_marquardt
    from heli_id.solvers.jacobian import fd_jacobian

    p = x0.size
    sc = np.ones(p) if isinstance(x_scale, str) else np.asarray(x_scale, float) * np.ones(p)
    lo, hi = (np.full(p, -np.inf), np.full(p, np.inf)) if bounds is None else bounds
    bounded = bool(np.isfinite(lo).any() or np.isfinite(hi).any())
    count = [0]

    def rr(z):
        count[0] += 1
        with np.errstate(all="ignore"):
            return np.asarray(fun(z * sc), float)

    def rj(z):
        r = rr(z)
        if callable(jac):
            with np.errstate(all="ignore"):
                return r, np.asarray(jac(z * sc), float).reshape(r.size, p) * sc
        return r, fd_jacobian(rr, z, r, rel=1e-8 if jac == "2-point" else 6e-6,
                              central=jac == "3-point", lower=lo / sc, upper=hi / sc)

    per_iter = 2 + (0 if callable(jac) else p * (2 if jac == "3-point" else 1))
    budget = max(1, max_nfev // per_iter)
    res = levenberg_marquardt(rj, rr, x0 / sc, lo / sc, hi / sc, max_iter=budget, ftol=tol,
                              mu0=MU0)
    if res.status == "converged":
        res = _gauss_newton_polish(rj, rr, res, lo / sc, hi / sc)
    x = res.x * sc
    J = res.jacobian / sc if res.jacobian.size else res.jacobian
    sol = _Solution(x, res.residual, J, _converged(res), res.status, count[0])
    return sol, ("lm-bounded" if bounded else "lm")


def _solve_minpack(fun, x0, jac, bounds, x_scale, tol, max_nfev):
    """scipy's ``least_squares`` (MINPACK's LM unbounded, TRF bounded): only when the first
    answer is poor, so that a fit that converges never imports ``scipy.optimize``."""
    from scipy.optimize import least_squares

    bounded = bounds is not None and (np.isfinite(bounds[0]).any() or np.isfinite(bounds[1]).any())
    method = "trf" if bounded else "lm"
    kw = dict(jac=jac, method=method, x_scale=x_scale, ftol=tol, xtol=tol, gtol=tol,
              max_nfev=max_nfev)
    if bounded:
        kw["bounds"] = bounds
    with np.errstate(all="ignore"):
        return least_squares(fun, x0, **kw), method


def _inside_bounds(x0: np.ndarray, bounds, p: int):
    """Bounds as arrays, and the start moved strictly inside them."""
    lo = np.asarray(bounds[0], float) * np.ones(p)
    hi = np.asarray(bounds[1], float) * np.ones(p)
    if np.any(lo >= hi):
        raise ValueError("every lower bound must be below its upper bound")
    x0 = np.clip(x0, lo, hi)
    inside = np.where(np.isfinite(hi - lo), 1e-10 * (hi - lo), 1e-10 * (1 + np.abs(x0)))
    return np.minimum(np.maximum(x0, lo + inside), hi - inside), (lo, hi)


def _jacobian_function(jac, fun):
    if callable(jac):
        return jac
    if jac == "complex-step":
        return complex_step_jacobian(fun)
    if jac in ("2-point", "3-point"):
        return jac
    raise ValueError("jac must be a callable, 'complex-step', '2-point' or '3-point'")


def _at_bounds(x: np.ndarray, bounds, names) -> list[str]:
    if bounds is None:
        return []
    lo, hi = bounds
    span = np.where(np.isfinite(hi - lo), hi - lo, 1 + np.abs(x))
    return [names[j] for j in range(x.size)
            if x[j] - lo[j] < 1e-6 * span[j] or hi[j] - x[j] < 1e-6 * span[j]]


def _default_poor(res: FitResult) -> bool:
    """Not converged, a non-finite cost, or a Jacobian that lost rank (a plateau)."""
    return (not res.success) or not np.isfinite(res.ssr) or not res.identifiability.identifiable


def nonlinear_lsq(fun: Residual, x0: Sequence[float], names: Sequence[str],
                  units: Sequence[str], *, jac: str | Callable = "complex-step",
                  bounds: tuple[Sequence[float], Sequence[float]] | None = None,
                  x_scale: str | Sequence[float] = "jac", tol: float = 1e-14,
                  max_nfev: int | None = None, restarts: int = 8,
                  poor: Callable[[FitResult], bool] | None = None,
                  spread: float = 10.0, sigma_known: bool = False,
                  method_label: str | None = None) -> FitResult:
    """Minimise ½‖fun(θ)‖² from ``x0``; see the module docstring.

    ``poor(result)`` says when a solution is not acceptable (default: not converged, a
    non-finite cost, or a Jacobian that lost rank: a solution on a plateau); then up to
    ``restarts`` deterministic starts are tried and the best acceptable solution kept.
    """
    x0 = np.asarray(x0, float)
    p = x0.size
    if len(names) != p or len(units) != p:
        raise ValueError("names, units and x0 must have one entry per parameter")
    if bounds is not None:
        x0, bounds = _inside_bounds(x0, bounds, p)
    jfun = _jacobian_function(jac, fun)

    def real_fun(x):
        return np.real(fun(x))

    r0 = real_fun(x0)
    if r0.ndim != 1:
        raise ValueError("the residual function must return a 1-D array")
    if r0.size < p:
        raise FitError(f"{r0.size} residuals for {p} parameters ({', '.join(names)})")
    poor = poor or _default_poor

    def one(start) -> FitResult:
        sol, meth = _solve(real_fun, start, jfun, bounds, x_scale, tol, max_nfev or 2000 * p)
        J = sol.jac if not callable(jfun) else np.real(jfun(sol.x))
        label = method_label or ("Levenberg-Marquardt" if meth == "lm"
                                 else "Levenberg-Marquardt (bounded)")
        return build_result(names, units, sol.x, sol.fun, J, method=label,
                            success=sol.success, message=sol.message,
                            nfev=int(sol.nfev), sigma_known=sigma_known,
                            at_bound=_at_bounds(sol.x, bounds, names))

    def minpack(start) -> FitResult:
        sol, meth = _solve_minpack(real_fun, start, jfun, bounds, x_scale, tol,
                                   max_nfev or 2000 * p)
        J = sol.jac if not callable(jfun) else np.real(jfun(sol.x))
        label = method_label or ("Levenberg-Marquardt (MINPACK)" if meth == "lm"
                                 else "trust-region reflective (bounded)")
        return build_result(names, units, sol.x, sol.fun, J, method=label,
                            success=bool(sol.status > 0), message=str(sol.message),
                            nfev=int(sol.nfev), sigma_known=sigma_known,
                            at_bound=_at_bounds(sol.x, bounds, names))

    best = one(x0)
    tried = 1
    if poor(best) and restarts > 0:
        lo, hi = (bounds if bounds is not None else (None, None))
        cands = [best] + [one(s) for s in deterministic_starts(x0, restarts, lower=lo,
                                                               upper=hi, spread=spread)]
        good = [c for c in cands if not poor(c) and np.isfinite(c.ssr)]
        if not good:
            # none acceptable: scipy's MINPACK/TRF from the start too (its trust region reaches
            # NIST's MGH17 from start 1, where this LM and its starts stop on plateaus); only
            # here, so that a fit that converges never imports scipy.optimize
            cands.append(minpack(x0))
            good = [c for c in cands if not poor(c) and np.isfinite(c.ssr)]
        tried = len(cands)
        pool = good or [c for c in cands if np.isfinite(c.ssr)] or cands
        best = min(pool, key=lambda c: c.ssr if np.isfinite(c.ssr) else np.inf)
    return replace(best, starts_tried=tried)
