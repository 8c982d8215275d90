"""The one result shape of every fit.

For residuals r(θ) (weighted where weights are given) with Jacobian J at the estimate,

    s² = ‖r‖² / (n − p),     Cov(θ) = s² · (JᵀJ)⁻¹,     se = √diag Cov,

computed from the singular value decomposition of J with its columns scaled to unit norm, so
that a rank-deficient problem is seen rather than inverted blindly, and rank is decided on the
parameters' combinations rather than on their units. Information criteria use the Gaussian
log-likelihood with the variance concentrated out: AIC = n·ln(SSR/n) + 2p,
BIC = n·ln(SSR/n) + p·ln n, and AICc
= AIC + 2k(k + 1)/(n − k − 1) with k = p + 1 (the noise variance counted).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from heli_id.solvers.identifiability import Identifiability, analyse, singular


@dataclass(kw_only=True)
class FitResult:
    """Estimates with their uncertainty and the diagnostics of one least-squares fit."""

    names: list[str]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    units: list[str]
    residuals: np.ndarray
    n_obs: int
    dof: int
    ssr: float
    identifiability: Identifiability
    success: bool = True
    message: str = ""
    method: str = ""
    nfev: int = 0
    jacobian: np.ndarray | None = field(default=None, repr=False)
    at_bound: list[str] = field(default_factory=list)
    starts_tried: int = 1

    def with_covariance(self, cov: np.ndarray) -> "FitResult":
        """The same fit with another covariance (robust, or with upstream parameters' part
        added), its standard errors from it."""
        cov = np.asarray(cov, float)
        return replace(self, covariance=cov, stderr=np.sqrt(np.clip(np.diag(cov), 0, None)))

    # ------------------------------------------------------------ statistics
    @property
    def s2(self) -> float:
        """Residual variance ‖r‖²/(n − p)."""
        return self.ssr / self.dof if self.dof > 0 else float("nan")

    @property
    def rmse(self) -> float:
        return float(np.sqrt(self.ssr / self.n_obs)) if self.n_obs else float("nan")

    @property
    def aic(self) -> float:
        n, p = self.n_obs, len(self.names)
        return float(n * np.log(max(self.ssr, 1e-300) / n) + 2 * p)

    @property
    def aicc(self) -> float:
        """AIC with the small-sample correction 2k(k + 1)/(n − k − 1), k = p + 1 (the
        coefficients and the noise variance; Hurvich & Tsai 1989); infinite when n ≤ k + 1."""
        n, k = self.n_obs, len(self.names) + 1
        return self.aic + 2 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0 else float("inf")

    @property
    def bic(self) -> float:
        n, p = self.n_obs, len(self.names)
        return float(n * np.log(max(self.ssr, 1e-300) / n) + p * np.log(n))

    @property
    def condition(self) -> float:
        return self.identifiability.condition

    @property
    def correlation(self) -> np.ndarray:
        se = np.sqrt(np.clip(np.diag(self.covariance), 0, None))
        with np.errstate(invalid="ignore", divide="ignore"):
            c = self.covariance / np.outer(se, se)
        return c

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def se(self, name: str) -> float:
        return float(self.stderr[self.names.index(name)])

    def confidence_interval(self, level: float = 0.95) -> np.ndarray:
        """Two-sided intervals θ ± t_{dof}·se (Student t: s² is estimated)."""
        from heli_id.solvers.distributions import t_ppf

        q = t_ppf(max(self.dof, 1), 0.5 + level / 2)
        return np.column_stack([self.values - q * self.stderr, self.values + q * self.stderr])

    def diagnostics(self) -> dict[str, Any]:
        """Plain values for parameter files, JSON and reports."""
        ci = self.confidence_interval()
        return {
            "method": self.method,
            "n_obs": int(self.n_obs),
            "dof": int(self.dof),
            "ssr": float(self.ssr),
            "rmse": self.rmse,
            "s": float(np.sqrt(self.s2)) if self.dof > 0 else float("nan"),
            "aic": self.aic,
            "bic": self.bic,
            "condition": float(self.condition),
            "singular_values": [float(x) for x in self.identifiability.singular_values],
            "correlation": {"names": list(self.names),      # undefined (∞/∞, 0/0) as 0
                            "matrix": np.round(np.clip(np.nan_to_num(
                                self.correlation, nan=0.0, posinf=0.0, neginf=0.0), -1, 1),
                                6).tolist()},
            "converged": bool(self.success),
            "nfev": int(self.nfev),
            "starts_tried": int(self.starts_tried),
            "ci95": {n: [float(a), float(b)] for n, (a, b) in zip(self.names, ci)},
        }

    def summary(self) -> str:
        lines = [f"{self.method}: n = {self.n_obs}, dof = {self.dof}, RMSE = {self.rmse:.4g}, "
                 f"AIC = {self.aic:.2f}, condition = {self.condition:.3g}"]
        for n, v, s, u in zip(self.names, self.values, self.stderr, self.units):
            lines.append(f"  {n:>10} = {v: .6g} ± {s:.3g} {u}")
        lines += [f"  warning: {w}" for w in self.identifiability.warnings]
        return "\n".join(lines)


def equilibrate(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J·D⁻¹, d, dead): the columns scaled to unit norm (D = diag d), so that rank is decided
    on the parameters' combinations and not on their units; ``dead`` marks columns that are
    zero (or not finite), left unscaled."""
    J = np.asarray(J, float)
    d = np.linalg.norm(J, axis=0)
    dead = ~np.isfinite(d) | (d == 0)
    d = np.where(dead, 1.0, d)
    return np.where(np.isfinite(J), J, 0.0) / d, d, dead


def scaled_svd(J: np.ndarray, u: bool = True):
    """SVD of the column-equilibrated J: (U, sv, Vt, d, keep, touched), ``keep`` the singular
    values above machine precision relative to the largest, ``touched`` the parameters in a
    direction J does not see (a dead column, or a dropped singular vector); U is None unless
    ``u`` (then a tall J's SVD is that of its R factor: :func:`identifiability.singular`)."""
    Js, d, dead = equilibrate(J)
    if u:
        U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    else:
        U, (sv, Vt) = None, singular(Js)
    tol = sv[0] * max(Js.shape) * np.finfo(float).eps if sv.size else 0.0
    keep = sv > tol
    touched = dead.copy()
    if not keep.all():
        touched |= np.abs(Vt[~keep]).max(axis=0) > 1e-8
    return U, sv, Vt, d, keep, touched


def covariance_from_jacobian(J: np.ndarray, ssr: float, dof: int,
                             sigma_known: bool = False) -> np.ndarray:
    """s²·(JᵀJ)⁻¹ from the SVD of the column-equilibrated J (``sigma_known``: residuals
    already divided by the true σ, s² = 1): with J = Js·D, (JᵀJ)⁻¹ = D⁻¹·V·Σ⁻²·Vᵀ·D⁻¹.

    Rank is decided on Js, whose condition is that of the parameters' combinations and not of
    their units (columns of scales 1, 1e8 and 1e-4 are as identifiable as three of scale 1).
    Directions whose singular values fall below machine precision relative to the largest
    get an infinite variance instead of a confident number.
    """
    p = J.shape[1]
    if J.size == 0:
        return np.zeros((p, p))
    _, sv, Vt, d, keep, touched = scaled_svd(J, u=False)
    s2 = 1.0 if sigma_known else (ssr / dof if dof > 0 else np.nan)
    with np.errstate(over="ignore", invalid="ignore"):     # a column of norm ~1e-200
        cov = (Vt[keep].T / sv[keep] ** 2) @ Vt[keep] / np.outer(d, d)
    cov[np.ix_(touched, touched)] = np.inf
    return cov * s2


def build_result(names, units, values, residuals, J, *, method, success=True, message="",
                 nfev=0, sigma_known=False, at_bound=(), starts_tried=1) -> FitResult:
    residuals = np.asarray(residuals, float)
    J = np.asarray(J, float)
    n, p = residuals.size, len(names)
    dof = n - p
    ssr = float(residuals @ residuals)
    cov = covariance_from_jacobian(J, ssr, dof, sigma_known)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    ident = analyse(J, names, np.asarray(values, float))
    return FitResult(names=list(names), values=np.asarray(values, float), stderr=se,
                     covariance=cov, units=list(units), residuals=residuals,
                     n_obs=n, dof=dof, ssr=ssr, identifiability=ident, success=success,
                     message=message, method=method, nfev=nfev, jacobian=J,
                     at_bound=list(at_bound),
                     starts_tried=starts_tried)


def solve_scaled(J: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The least-squares solution X of J·X ≈ B (minimum norm along directions J does not see),
    from the SVD of the column-equilibrated J: (JᵀJ)⁻¹JᵀB without forming JᵀJ."""
    U, sv, Vt, d, keep, _ = scaled_svd(J)
    return ((Vt[keep].T / sv[keep]) / d[:, None]) @ (U[:, keep].T @ np.asarray(B, float))
