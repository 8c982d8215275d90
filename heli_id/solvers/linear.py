"""Linear least squares, weighted or not, with or without intercept (the caller builds X).

Minimises ‖W^{1/2}(y − Xθ)‖². With relative weights (``sigma_known=False``) the residual
variance is estimated from the residuals, Cov = s²(XᵀWX)⁻¹; with ``sigma_known=True`` the
weights are 1/σ² of the data and Cov = (XᵀWX)⁻¹.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from heli_id.errors import FitError
from heli_id.solvers.result import FitResult, build_result


def linear_lsq(X: np.ndarray, y: np.ndarray, names: Sequence[str], units: Sequence[str], *,
               weights: np.ndarray | None = None, sigma_known: bool = False,
               method: str = "linear least squares") -> FitResult:
    X = np.asarray(X, float)
    y = np.asarray(y, float)
    if X.ndim == 1:
        X = X[:, None]
    n, p = X.shape
    if n < p:
        raise FitError(f"{method}: {n} points for {p} parameters ({', '.join(names)})")
    w = np.ones(n) if weights is None else np.asarray(weights, float)
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise FitError(f"{method}: weights must be finite and non-negative")
    sw = np.sqrt(w)
    A = X * sw[:, None]
    b = y * sw
    theta, *_ = np.linalg.lstsq(A, b, rcond=None)
    r = b - A @ theta
    # residual vector r = b − Aθ, Jacobian of (Aθ − b) is A
    return build_result(names, units, theta, r, A, method=method, sigma_known=sigma_known)
