"""The cost along each parameter, for the report (quality.md: identifiability seen).

``profile``: for each parameter θ_j on a grid θ̂_j ± span·se_j the other parameters are
re-minimised (warm-started), and Δ = (SSR(θ_j) − SSR_min)/s² is recorded: for a well-determined
parameter a parabola reaching 1 at ±1 se (3.84 at the 95 % limits); a flat or one-sided curve
shows what the data do not determine. ``slice``: the same along θ_j with the others held at
the estimate (cheap, for the large simulation fits).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def grid(value: float, se: float, span: float = 3.0, n: int = 9) -> np.ndarray:
    if not np.isfinite(se) or se <= 0:
        se = 0.05 * abs(value) if value else 1e-3
    return value + np.linspace(-span, span, n) * se


def profile(fun: Callable[[np.ndarray], np.ndarray], fit, *, names: Sequence[str] | None = None,
            span: float = 3.0, n: int = 9, bounds=None) -> None:
    """Fill ``fit.profiles`` by re-minimising the other parameters at each grid point."""
    from scipy.optimize import least_squares

    names = list(names or fit.names)
    p = len(fit.names)
    s2 = fit.s2 if np.isfinite(fit.s2) and fit.s2 > 0 else 1.0
    for name in names:
        j = fit.names.index(name)
        g = grid(fit.values[j], fit.stderr[j], span, n)
        others = [i for i in range(p) if i != j]
        out = []
        x = fit.values[others].copy()
        for v in g:
            if others:
                def r(xo, v=v):
                    th = np.empty(p)
                    th[j] = v
                    th[others] = xo
                    return np.real(fun(th))
                lo = -np.inf if bounds is None else np.asarray(bounds[0])[others]
                hi = np.inf if bounds is None else np.asarray(bounds[1])[others]
                try:
                    sol = least_squares(r, np.clip(x, lo, hi) if bounds is not None else x,
                                        bounds=(lo, hi), x_scale="jac", max_nfev=200)
                    x, rr = sol.x, sol.fun
                except ValueError:
                    rr = r(x)
            else:
                th = fit.values.copy()
                th[j] = v
                rr = np.real(fun(th))
            out.append(float((rr @ rr - fit.ssr) / s2))
        fit.profiles[name] = (g.tolist(), out)
    fit.profile_kind = "profile (others re-fitted)"


def slices(residual: Callable[[np.ndarray], np.ndarray], values: np.ndarray, se: np.ndarray,
           names: Sequence[str], which: Sequence[int], ssr: float, s2: float, fit,
           span: float = 3.0, n: int = 9) -> None:
    """Fill ``fit.profiles`` with cost slices (others held at the estimate)."""
    s2 = s2 if np.isfinite(s2) and s2 > 0 else 1.0
    for j in which:
        g = grid(values[j], se[j], span, n)
        out = []
        for v in g:
            th = np.array(values, float)
            th[j] = v
            r = residual(th)
            out.append(float((r @ r - ssr) / s2))
        fit.profiles[names[j]] = (g.tolist(), out)
    fit.profile_kind = "slice (others held at the estimate)"
