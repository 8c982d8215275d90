"""The one numerical Jacobian of the tree: :func:`fd_jacobian`, forward or central
differences, for the fits without exact derivatives (the NIST-checked nonlinear least
squares' "2-point"/"3-point", the state-space refinement's fallback) and for the delta method
(:mod:`heli_id.solvers.uncertainty`).

Steps are ``rel·|x_j|``, with ``floor`` below which |x_j| does not go and ``zero_scale`` in
place of |x_j| where x_j = 0 (MINPACK's rule is rel where x_j = 0: ``zero_scale = 1``,
``floor = 0``), or given per coordinate (``steps``; a zero step gives a zero column). Within
bounds ``[lower, upper]`` a forward step that would leave them goes backwards, and a central
difference is taken over the part of the interval inside them.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def fd_steps(x: np.ndarray, rel: float, floor: float = 0.0, zero_scale: float = 1.0
             ) -> np.ndarray:
    """rel·|x_j| (at least rel·floor; rel·zero_scale where x_j = 0)."""
    ax = np.abs(x)
    return rel * np.where(x == 0, zero_scale, np.maximum(ax, floor))


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], x: Sequence[float],
                f0: np.ndarray | None = None, *, rel: float = 1.5e-8, floor: float = 0.0,
                zero_scale: float = 1.0, central: bool = False,
                steps: Sequence[float] | None = None, lower=None,
                upper=None) -> np.ndarray:
    """∂f/∂x (rows: f's entries, columns: x's) by forward or central differences (see the
    module's docstring); ``f0``: f(x) when already computed (forward differences)."""
    x = np.asarray(x, float)
    h = np.asarray(steps, float) if steps is not None else fd_steps(x, rel, floor, zero_scale)
    bounded = lower is not None or upper is not None
    lo = np.full(x.size, -np.inf) if lower is None else np.asarray(lower, float)
    hi = np.full(x.size, np.inf) if upper is None else np.asarray(upper, float)
    if f0 is None and (not central or not x.size):
        f0 = f(x)
    m = np.size(f0) if f0 is not None else None
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        if h[j] == 0:
            cols.append(np.zeros(m if m is not None else np.size(f(x))))
            continue
        if central:
            if bounded:
                up = min(x[j] + h[j], hi[j]) - x[j]
                dn = x[j] - max(x[j] - h[j], lo[j])
                e[j] = 1.0
                cols.append((np.asarray(f(x + up * e), float) -
                             np.asarray(f(x - dn * e), float)) / (up + dn))
            else:
                e[j] = h[j]
                cols.append((np.asarray(f(x + e), float) - np.asarray(f(x - e), float))
                            / (2 * h[j]))
            continue
        if bounded:
            up = min(x[j] + h[j], hi[j]) - x[j]
            e[j] = up if up > 0 else -h[j]
        else:
            e[j] = h[j]
        cols.append((np.asarray(f(x + e), float) - np.asarray(f0, float)) / e[j])
    if not cols:
        return np.zeros((np.size(f0), 0))
    return np.column_stack([np.atleast_1d(c) for c in cols])
