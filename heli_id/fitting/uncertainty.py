"""Standard errors beyond s²·(JᵀJ)⁻¹, each written once.

- The delta method: for θ = f(x) with Cov(x) = Σ, Cov(θ) ≈ G·Σ·Gᵀ with G = ∂f/∂x by central
  differences (``jacobian``, ``delta_method``); several independent inputs with one standard
  error each (the upstream parameters of a fit) through ``propagate_independent``.
- Block means: a mean of correlated samples (slow drift, quantisation, vibration) has the
  standard error of the scatter of its block means, not σ/√n (``block_mean_se``).
- Newey-West: least-squares coefficients whose residuals are correlated (smoothed derivatives)
  get the heteroscedasticity-and-autocorrelation-consistent covariance
  (XᵀX)⁻¹·S·(XᵀX)⁻¹, S = Σ_l w_l·Σ_k g_k·g_{k−l}ᵀ with Bartlett weights w_l = 1 − l/(L + 1)
  (Newey & West, Econometrica 1987) (``hac_covariance``).
"""

from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np


def jacobian(f: Callable[[np.ndarray], np.ndarray], x: Sequence[float],
             steps: Sequence[float] | None = None, rel: float = 1e-6) -> np.ndarray:
    """∂f/∂x by central differences; ``steps`` per coordinate (default rel·max(|x|, 1e-6))."""
    x = np.asarray(x, float)
    h = (np.asarray(steps, float) if steps is not None
         else rel * np.maximum(np.abs(x), 1e-6))
    cols = []
    for j in range(x.size):
        if h[j] == 0:
            cols.append(np.zeros(np.size(f(x))))
            continue
        e = np.zeros(x.size)
        e[j] = h[j]
        cols.append((np.asarray(f(x + e), float) - np.asarray(f(x - e), float)) / (2 * h[j]))
    return np.column_stack(cols) if cols else np.zeros((np.size(f(x)), 0))


def delta_method(f: Callable[[np.ndarray], np.ndarray], x: Sequence[float],
                 cov: np.ndarray, steps: Sequence[float] | None = None,
                 rel: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(f(x), G·cov·Gᵀ)."""
    x = np.asarray(x, float)
    G = jacobian(f, x, steps, rel)
    return np.atleast_1d(np.asarray(f(x), float)), G @ np.asarray(cov, float) @ G.T


def propagate_independent(f: Callable[[dict[str, float]], np.ndarray],
                          values: Mapping[str, float],
                          stderrs: Mapping[str, float | None]) -> np.ndarray:
    """Covariance of f(values) from independent inputs with the given standard errors (those
    without one, or with 0, contribute nothing; an infinite one, an input not identifiable,
    makes every output that depends on it not identifiable either: an infinite variance).
    f takes a dict of all the values."""
    keys = [k for k in values if stderrs.get(k) and math.isfinite(stderrs[k])]
    base = dict(values)
    unknown = [k for k in values if stderrs.get(k) == math.inf]
    if unknown:
        cov = propagate_independent(f, values, {k: v for k, v in stderrs.items()
                                                if k not in unknown})
        y0 = np.asarray(f(base), float).ravel()
        for k in unknown:
            h = max(1e-6 * abs(base[k]), 1e-9)
            dy = np.asarray(f({**base, k: base[k] + h}), float).ravel() - y0
            hit = np.flatnonzero(np.abs(dy) > 1e-12 * (np.abs(y0) + 1e-300))
            cov[hit, hit] = math.inf
        return cov
    if not keys:
        n = np.size(f(base))
        return np.zeros((n, n))

    def g(x):
        return np.asarray(f({**base, **dict(zip(keys, x))}), float)
    x = np.array([base[k] for k in keys], float)
    se = np.array([stderrs[k] for k in keys], float)
    steps = np.maximum(1e-6 * np.abs(x), 1e-3 * se)
    return delta_method(g, x, np.diag(se ** 2), steps)[1]


def cluster_covariance(J: np.ndarray, r: np.ndarray, sizes) -> np.ndarray:
    """Cluster-robust ("sandwich") covariance of least-squares estimates whose residuals are
    correlated within clusters of consecutive rows (``sizes``) and independent across them:
    (JᵀJ)⁻¹·Σ_c J_cᵀ r_c r_cᵀ J_c·(JᵀJ)⁻¹, times G/(G − 1) for G clusters; equal to s²·(JᵀJ)⁻¹
    on average when the residuals are white. Computed from the SVD of the column-scaled J (the
    condition number not squared); a direction J does not see gets an infinite variance."""
    J, r = np.asarray(J, float), np.asarray(r, float)
    edges = np.cumsum([0, *sizes])
    if edges[-1] != r.size or J.shape[0] != r.size:
        raise ValueError("cluster sizes do not add up to the residuals")
    d = np.linalg.norm(J, axis=0)
    dead = d == 0
    Js = J / np.where(dead, 1.0, d)
    U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    tol = sv[0] * max(Js.shape) * np.finfo(float).eps if sv.size else 0.0
    keep = sv > tol
    # (JsᵀJs)⁻¹Jsᵀ = V·Σ⁻¹·Uᵀ on the kept directions: each cluster's influence on the estimate
    infl = np.array([(Vt[keep].T / sv[keep]) @ (U[a:b, keep].T @ r[a:b])
                     for a, b in zip(edges[:-1], edges[1:])])
    G = len(sizes)
    cov = infl.T @ infl * (G / max(G - 1, 1)) / np.outer(np.where(dead, 1.0, d),
                                                          np.where(dead, 1.0, d))
    touched = dead.copy()
    if not keep.all():
        touched |= np.abs(Vt[~keep]).max(axis=0) > 1e-8
    cov[np.ix_(touched, touched)] = np.inf
    return cov


def block_mean_se(x: np.ndarray, blocks: int = 10) -> float:
    """Standard error of the mean of correlated samples from the scatter of block means."""
    x = np.asarray(x, float)
    nb = min(blocks, max(2, x.size // 5))
    if x.size < 2:
        return float("nan")
    means = np.array([c.mean() for c in np.array_split(x, nb)])
    return float(means.std(ddof=1) / math.sqrt(means.size))


def hac_covariance(X: np.ndarray, e: np.ndarray, lag: int) -> np.ndarray:
    """Newey-West covariance of the least-squares coefficients of y = Xθ + e."""
    X = np.asarray(X, float)
    if X.ndim == 1:
        X = X[:, None]
    G = X * np.asarray(e, float)[:, None]
    S = G.T @ G
    for k in range(1, lag + 1):
        w = 1 - k / (lag + 1)
        Gk = G[k:].T @ G[:-k]
        S += w * (Gk + Gk.T)
    XtX_inv = np.linalg.inv(X.T @ X)
    return XtX_inv @ S @ XtX_inv
