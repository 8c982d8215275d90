"""Standard errors beyond s²·(JᵀJ)⁻¹, each written once.

- The delta method: for θ = f(x) with Cov(x) = Σ, Cov(θ) ≈ G·Σ·Gᵀ with G = ∂f/∂x by central
  differences (``jacobian``, ``delta_method``); several independent inputs with one standard
  error each (the upstream parameters of a fit) through ``propagate_independent``.
- Several outputs of one fit, each with its own noise level: the sandwich with one residual
  variance per output (``per_output_covariance``), the white-noise errors of a multi-output
  fit whose weights do not equalise the outputs' noise.
- Block means: a mean of correlated samples (slow drift, quantisation, vibration) has the
  standard error of the scatter of its block means, not σ/√n (``block_mean_se``).
- Newey-West: least-squares coefficients whose residuals are correlated (smoothed derivatives)
  get the heteroscedasticity-and-autocorrelation-consistent covariance
  (XᵀX)⁻¹·S·(XᵀX)⁻¹, S = Σ_l w_l·Σ_k g_k·g_{k−l}ᵀ with Bartlett weights w_l = 1 − l/(L + 1)
  (Newey & West, Econometrica 1987) (``hac_covariance``); for any least-squares fit whose
  residuals fail the whiteness test, with the lag from the residuals' correlation length,
  records kept apart and several outputs' rows of one sample summed (``robust_covariance``),
  the published errors scaled by Kiefer and Vogelsang's fixed-b factor so that ± 1.96·se is
  a 95 % interval (``coloured_residual_errors``, the policy of the simulation fits).
  Every sandwich is formed from the SVD of the column-scaled Jacobian, never from JᵀJ.
"""

from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np

from heli_id.solvers.jacobian import fd_jacobian


def jacobian(f: Callable[[np.ndarray], np.ndarray], x: Sequence[float],
             steps: Sequence[float] | None = None, rel: float = 1e-6) -> np.ndarray:
    """∂f/∂x by central differences; ``steps`` per coordinate (default rel·max(|x|, 1e-6))."""
    return fd_jacobian(f, x, central=True, steps=steps, rel=rel, floor=1e-6, zero_scale=1e-6)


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


def _influence(J: np.ndarray, r: np.ndarray):
    """Each row's share of the estimate's error, in the kept directions of the column-scaled
    J = U·Σ·Vᵀ·D: θ̂ − θ ≈ M·Σ_k a_k with a_k = U_kᵀ·r_k and M = D⁻¹·V·Σ⁻¹. Returns (a, back,
    touched): ``back`` maps a covariance S of Σa to θ's, M·S·Mᵀ (infinite along a direction J
    does not see), ``touched`` the parameters in such a direction."""
    from heli_id.solvers.result import scaled_svd

    U, sv, Vt, d, keep, touched = scaled_svd(J)
    a = U[:, keep] * r[:, None]
    M = (Vt[keep].T / sv[keep]) / d[:, None]

    def back(S):
        cov = M @ S @ M.T
        cov[np.ix_(touched, touched)] = np.inf
        return cov
    return a, back, touched


def per_output_covariance(J: np.ndarray, r: np.ndarray, rows_per_step: int) -> np.ndarray:
    """Covariance of least-squares estimates over several outputs whose residuals have one
    variance each (rows interleaved, ``rows_per_step`` outputs per time step: output i in rows
    i, i + ny, …): the sandwich (JᵀJ)⁻¹·(Σ_i σ̂_i²·J_iᵀJ_i)·(JᵀJ)⁻¹ of the estimator actually
    computed, σ̂_i² = ‖r_i‖²/(n_i − h_i) with h_i the leverage the fit spends on output i
    (the trace of the hat matrix over its rows; Σ_i h_i = rank J). One pooled s²·(JᵀJ)⁻¹ is
    right only when every output's weighted noise is alike: with weights that do not make it
    so (each output's spread), the outputs weighted least would take the pooled variance of
    the others (their errors too large) and the others theirs (too small). Equal to
    s²·(JᵀJ)⁻¹ when the variances are equal; from the SVD of the column-scaled J."""
    J, r = np.asarray(J, float), np.asarray(r, float)
    if J.shape[0] != r.size or r.size % rows_per_step:
        raise ValueError("the Jacobian's rows, the residuals and the outputs do not match")
    Uk, back, _ = _influence(J, np.ones(r.size))
    lev = np.einsum("ij,ij->i", Uk, Uk)
    S = np.zeros((Uk.shape[1], Uk.shape[1]))
    for i in range(rows_per_step):
        Ui, ri = Uk[i::rows_per_step], r[i::rows_per_step]
        room = ri.size - lev[i::rows_per_step].sum()
        S += (ri @ ri / room if room > 0 else np.nan) * (Ui.T @ Ui)
    return back(S)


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
    a, back, _ = _influence(J, r)
    infl = np.array([a[i:j].sum(axis=0) for i, j in zip(edges[:-1], edges[1:])])
    G = len(sizes)
    return back(infl.T @ infl * (G / max(G - 1, 1)))


def block_mean_se(x: np.ndarray, blocks: int = 10) -> float:
    """Standard error of the mean of correlated samples from the scatter of block means."""
    x = np.asarray(x, float)
    nb = min(blocks, max(2, x.size // 5))
    if x.size < 2:
        return float("nan")
    means = np.array([c.mean() for c in np.array_split(x, nb)])
    return float(means.std(ddof=1) / math.sqrt(means.size))


def _steps(x: np.ndarray, rows_per_step: int) -> np.ndarray:
    """Rows summed per time step (several outputs' rows of one sample: one score)."""
    if rows_per_step == 1:
        return x
    return x.reshape(-1, rows_per_step, *x.shape[1:]).sum(axis=1)


def _segments(n: int, segments, rows_per_step: int) -> list[tuple[int, int]]:
    """(start, stop) in time steps of each independent segment (a record)."""
    sizes = [n] if segments is None else list(segments)
    if sum(sizes) != n or any(s % rows_per_step for s in sizes):
        raise ValueError("segment sizes do not add up to the residuals")
    edges = np.cumsum([0, *[s // rows_per_step for s in sizes]])
    return list(zip(edges[:-1], edges[1:]))


def correlation_length(residuals: np.ndarray, segments=None, rows_per_step: int = 1) -> int:
    """The residuals' correlation length [samples]: the first lag at which their
    autocorrelation falls inside the 99 % band of white noise (±2.576/√n), the longest over
    the outputs (``rows_per_step`` rows of one sample, interleaved) and segments."""
    r = np.asarray(residuals, float)
    longest = 1
    for i, j in _segments(r.size, segments, rows_per_step):
        block = r[i * rows_per_step:j * rows_per_step].reshape(-1, rows_per_step)
        for e in block.T:
            e = e - e.mean()
            n = e.size
            if n < 8 or not np.any(e):
                continue
            f = np.fft.rfft(e, 2 * n)
            acf = np.fft.irfft(f * np.conj(f))[: n // 2]
            rho = acf / acf[0]
            inside = np.flatnonzero(rho[1:] <= 2.5758293035489 / np.sqrt(n))
            longest = max(longest, int(inside[0]) + 1 if inside.size else n // 2)
    return longest


def hac_lag(residuals: np.ndarray, segments=None, rows_per_step: int = 1) -> int:
    """Bartlett truncation lag of the Newey-West covariance: three correlation lengths (the
    kernel's bias, about ℓ/L of the variance for an AR(1) of correlation length ℓ, is then a
    few per cent of the standard error), at least Newey & West's 4·(n/100)^(2/9), at most a
    quarter of the shortest segment."""
    return _lag_and_cap(residuals, segments, rows_per_step)[0]


def _lag_and_cap(residuals, segments=None, rows_per_step: int = 1) -> tuple[int, bool]:
    """(:func:`hac_lag`, whether the quarter of the shortest segment cut its three
    correlation lengths short)."""
    r = np.asarray(residuals, float)
    parts = _segments(r.size, segments, rows_per_step)
    n = sum(j - i for i, j in parts)
    shortest = min(j - i for i, j in parts)
    ell = correlation_length(r, segments, rows_per_step)
    lag = max(3 * ell, int(4 * (n / 100) ** (2 / 9)))
    return int(max(1, min(lag, shortest // 4))), 3 * ell > shortest // 4


def fixed_b_factor(lag: int, steps: int) -> float:
    """c(b)/1.96 for the Bartlett kernel at b = (L + 1)/T (Kiefer & Vogelsang, Econometric
    Theory 2005: the 97.5 % point of the HAC t-statistic, c(b) = 1.96 + 2.9694b + 0.416b² −
    0.5324b³): the factor that makes value ± 1.96·se a 95 % interval although the long-run
    variance is itself estimated from the same record."""
    b = min((lag + 1) / max(steps, 1), 1.0)
    return (1.96 + 2.9694 * b + 0.416 * b ** 2 - 0.5324 * b ** 3) / 1.96


def robust_covariance(J: np.ndarray, residuals: np.ndarray, lag: int | None = None, *,
                      segments: Sequence[int] | None = None, rows_per_step: int = 1,
                      dof: int | None = None, fixed_b: bool = False) -> np.ndarray:
    """Newey-West (HAC) sandwich covariance of least-squares estimates whose residuals are
    autocorrelated: (JᵀJ)⁻¹·S·(JᵀJ)⁻¹, S = Σ_{|l|≤L} (1 − |l|/(L + 1))·Σ_k g_k·g_{k−l}ᵀ over
    the scores g_k = J_kᵀ·r_k, times n/dof (Newey & West, Econometrica 1987). J is the
    Jacobian of the residuals (raw or column-scaled: it is equilibrated here, and the
    sandwich is formed in the kept directions of its SVD, never from JᵀJ; a direction J does
    not see gets an infinite variance). ``lag`` L defaults to :func:`hac_lag`. ``segments``:
    row counts of independent records (no products across them); ``rows_per_step``: rows of
    one time step (several outputs, interleaved), whose scores are summed before the lags.
    ``fixed_b``: scaled by :func:`fixed_b_factor`² (the errors a 95 % interval ± 1.96·se
    needs, the published ones)."""
    J, r = np.asarray(J, float), np.asarray(residuals, float)
    if J.ndim == 1:
        J = J[:, None]
    if J.shape[0] != r.size:
        raise ValueError("the Jacobian's rows and the residuals differ in number")
    if lag is None:
        lag = hac_lag(r, segments, rows_per_step)
    a, back, _ = _influence(J, r)
    n, p = r.size, J.shape[1]
    dof = n - p if dof is None else dof
    S = long_run_covariance(a, lag, segments=segments, rows_per_step=rows_per_step)
    k = fixed_b_factor(lag, n // rows_per_step) ** 2 if fixed_b else 1.0
    return back(S * (k * n / dof if dof > 0 else np.nan))


def long_run_covariance(scores: np.ndarray, lag: int, *, segments: Sequence[int] | None = None,
                        rows_per_step: int = 1) -> np.ndarray:
    """Σ_{|l|≤L} (1 − |l|/(L + 1))·Σ_k g_k·g_{k−l}ᵀ of score rows g (Bartlett weights), within
    each segment, several rows of one time step summed first."""
    scores = np.asarray(scores, float)
    S = np.zeros((scores.shape[1], scores.shape[1]))
    for i, j in _segments(scores.shape[0], segments, rows_per_step):
        g = _steps(scores[i * rows_per_step:j * rows_per_step], rows_per_step)
        S += g.T @ g
        for k in range(1, min(lag, g.shape[0] - 1) + 1):
            Gk = g[k:].T @ g[:-k]
            S += (1 - k / (lag + 1)) * (Gk + Gk.T)
    return S


def hac_covariance(X: np.ndarray, e: np.ndarray, lag: int) -> np.ndarray:
    """Newey-West covariance of the least-squares coefficients of y = Xθ + e (the plain
    estimator, without the n/dof factor), from the column-scaled SVD of X."""
    X = np.asarray(X, float)
    return robust_covariance(X, e, lag, dof=np.asarray(e).size)


def no_smaller_than(cov: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """``cov`` with each variance raised to at least ``floor``'s (D·cov·D, D diagonal, so it
    stays a covariance and keeps its correlations). The published robust errors are never
    below the white-noise ones: a sandwich underestimates a parameter whose information sits
    in a few high-leverage samples (an initial state, seen in the first samples only, where
    the residuals are small because that parameter fits them), and coloured residuals are no
    reason to trust a fit more than white ones would."""
    cov = np.array(cov, float)
    vc, vf = np.diag(cov).copy(), np.diag(floor)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(vc) & np.isfinite(vf) & (vc > 0)
        ratio = np.where(ok, np.sqrt(np.maximum(vf / np.where(ok, vc, 1.0), 1.0)), 1.0)
    cov = cov * np.outer(ratio, ratio)
    lost = np.isfinite(vf) & (vf > 0) & (vc <= 0)       # none left (or −0 by rounding): floor
    cov[lost, :] = 0.0
    cov[:, lost] = 0.0
    cov[lost, lost] = vf[lost]
    return cov


def coloured_residual_errors(fit, white: bool, *, segments: Sequence[int] | None = None,
                             rows_per_step: int = 1, scores=None):
    """The stderr policy of the simulation fits (tf, arx, greybox, ss): white residuals keep
    s²·(JᵀJ)⁻¹; residuals that fail the whiteness test get the Newey-West sandwich over their
    correlation length (:func:`robust_covariance` on ``fit.jacobian`` and ``fit.residuals``).
    ``scores``: (influence rows, back) for a fit that is not plain least squares (IV), see
    :func:`long_run_covariance`. Returns (fit, diagnostics): the diagnostics say which errors
    are published (``stderr_kind``) and keep the white-noise ones (``stderr_white``). The
    published errors are scaled by the fixed-b factor and never below the white-noise ones
    (:func:`no_smaller_than`)."""
    if white or fit.jacobian is None and scores is None:
        kind = ("white residuals" if white else
                "white residuals (no Jacobian kept for a robust estimate)")
        return fit, {"stderr_kind": kind}
    r = np.asarray(fit.residuals, float)
    ell = correlation_length(r, segments, rows_per_step)
    lag, capped = _lag_and_cap(r, segments, rows_per_step)
    k = fixed_b_factor(lag, r.size // rows_per_step)
    if scores is None:
        cov = robust_covariance(fit.jacobian, r, lag, segments=segments,
                                rows_per_step=rows_per_step, dof=fit.dof, fixed_b=True)
    else:
        h, back = scores
        cov = back(long_run_covariance(h, lag, segments=segments, rows_per_step=rows_per_step)
                   * (k * k * r.size / fit.dof if fit.dof > 0 else np.nan))
    out = fit.with_covariance(no_smaller_than(cov, fit.covariance))
    diag = {"stderr_kind": f"Newey-West (HAC) sandwich, Bartlett lag {lag} samples, fixed-b "
                           f"factor {k:.3f}: the residuals are not white (correlation length "
                           f"{ell} samples), so s²·(JᵀJ)⁻¹ would be overconfident",
            "stderr_white": {n: float(s) for n, s in zip(fit.names, fit.stderr)},
            "hac_lag_samples": int(lag), "residual_correlation_length_samples": int(ell),
            "hac_fixed_b_factor": float(k),
            "stderr_floor": "never below the white-noise errors"}
    if capped:
        steps = min(j - i for i, j in _segments(r.size, segments, rows_per_step))
        diag["stderr_caveat"] = (
            f"the residuals stay correlated over {ell} samples, {100 * ell / steps:.0f} % of "
            f"the record{'s' if segments is not None and len(segments) > 1 else ''}: too few "
            "independent stretches to estimate the standard errors well (they may still be "
            "too small); a longer record, or a model that leaves whiter residuals, settles "
            "them")
    return out, diag
