"""The cost along each parameter, for the report (quality.md: identifiability seen).

``profile``: for each parameter θ_j on a grid θ̂_j ± span·se_j the other parameters are
re-minimised (warm-started), and Δ = (SSR(θ_j) − SSR_min)/s² is recorded: for a well-determined
parameter a parabola reaching 1 at ±1 se (3.84 at the 95 % limits); a flat or one-sided curve
shows what the data do not determine. ``slices``: the same along θ_j with the others held at
the estimate (cheap, for the large simulation fits).

Both are computed only when a report is drawn, and return a :class:`CostCurves` rather than
writing onto the fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np


@dataclass(frozen=True)
class CostCurves:
    """name -> (parameter values, Δcost/s²), and how they were computed."""

    kind: str
    curves: dict[str, tuple[list[float], list[float]]] = field(default_factory=dict)
    # slices: the half-width where the slice reaches Δ = 1 (its own curvature), and the
    # published standard error it is drawn beside
    widths: dict[str, float] = field(default_factory=dict)
    stderr: dict[str, float] = field(default_factory=dict)


def grid(value: float, se: float, span: float = 3.0, n: int = 9) -> np.ndarray:
    if not np.isfinite(se) or se <= 0:
        se = 0.05 * abs(value) if value else 1e-3
    return value + np.linspace(-span, span, n) * se


def _refit_others(fun, fit, j, v, x, bounds):
    """SSR with θ_j held at v and the others re-fitted from x; (new x, residuals)."""
    from scipy.optimize import least_squares

    p = len(fit.names)
    others = [i for i in range(p) if i != j]

    def r(xo):
        th = np.empty(p)
        th[j] = v
        th[others] = xo
        return np.real(fun(th))
    lo = -np.inf if bounds is None else np.asarray(bounds[0])[others]
    hi = np.inf if bounds is None else np.asarray(bounds[1])[others]
    try:
        sol = least_squares(r, np.clip(x, lo, hi) if bounds is not None else x,
                            bounds=(lo, hi), x_scale="jac", max_nfev=200)
        return sol.x, sol.fun
    except ValueError:
        return x, r(x)


def profile(fun: Callable[[np.ndarray], np.ndarray], fit, *, names: Sequence[str] | None = None,
            span: float = 3.0, n: int = 9, bounds=None) -> CostCurves:
    """Profiles of the cost, the other parameters re-minimised at each grid point."""
    names = list(names or fit.names)
    p = len(fit.names)
    s2 = fit.s2 if np.isfinite(fit.s2) and fit.s2 > 0 else 1.0
    curves = {}
    for name in names:
        j = fit.names.index(name)
        g = grid(fit.values[j], fit.stderr[j], span, n)
        x = fit.values[[i for i in range(p) if i != j]].copy()
        out = []
        for v in g:
            if p > 1:
                x, rr = _refit_others(fun, fit, j, v, x, bounds)
            else:
                th = fit.values.copy()
                th[j] = v
                rr = np.real(fun(th))
            out.append(float((rr @ rr - fit.ssr) / s2))
        curves[name] = (g.tolist(), out)
    return CostCurves("profile (others re-fitted)", curves)


def slice_width(cost: Callable[[float], float], value: float, h: float,
                rounds: int = 3) -> float:
    """The half-width w at which a slice Δ(θ) reaches 1 (Δ ≈ (δ/w)² near the minimum),
    from its own curvature probed at ±h and then at ±w: the grid a slice is drawn over, so
    that its parabola shows whatever the published error (a parameter correlated with others
    has a slice far narrower than its standard error)."""
    w = h
    for _ in range(rounds):
        c = 0.5 * (cost(value + w) + cost(value - w)) / w ** 2
        if not np.isfinite(c) or c <= 0:
            return w
        new = 1.0 / np.sqrt(c)
        if abs(new - w) < 0.05 * w:
            return float(new)
        w = float(new)
    return w


def slices(residual: Callable[[np.ndarray], np.ndarray], values: np.ndarray, se: np.ndarray,
           names: Sequence[str], which: Sequence[int], ssr: float, s2: float,
           span: float = 3.0, n: int = 9) -> CostCurves:
    """Cost slices (others held at the estimate), each over ±``span`` of its own width
    (:func:`slice_width`), with the published standard errors beside."""
    s2 = s2 if np.isfinite(s2) and s2 > 0 else 1.0
    curves, widths, errs = {}, {}, {}
    for j in which:
        def cost(v, j=j):
            th = np.array(values, float)
            th[j] = v
            r = residual(th)
            return float((r @ r - ssr) / s2)
        h = grid(values[j], se[j], 1.0, 3)[-1] - values[j]
        w = slice_width(cost, float(values[j]), float(h))
        g = values[j] + np.linspace(-span, span, n) * w
        curves[names[j]] = (g.tolist(), [cost(v) for v in g])
        widths[names[j]], errs[names[j]] = float(w), float(se[j])
    return CostCurves("slice (others held at the estimate)", curves, widths, errs)
