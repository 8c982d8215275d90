"""Residual analysis: fit %, autocorrelation and input-residual cross-correlation tests.

fit % = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖), as MATLAB's ``compare`` defines it.
For N residuals the sample autocorrelation at lags 1..m of white noise is approximately
N(0, 1/N): the 99 % band is ±2.576/√N. The portmanteau statistic Q = N·Σ ρ_k² (Box-Pierce)
is χ²(m) under whiteness. The cross-correlation of residuals with a past input has the same
band when the residuals are white; its joint test weighs the lags by the input's own
autocorrelation (Ljung, System Identification, 2nd ed., §16.6).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, Sequence

import numpy as np

from heli_id.solvers.metrics import fit_percent

Z99 = 2.5758293035489


FFT_LAGS = 64      # beyond this many lags, xcorr takes them all from one FFT


def xcorr(a: np.ndarray, b: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Sample cross-correlation of a(k) with b(k − τ) at the lags τ (means removed)."""
    a = a - a.mean()
    b = b - b.mean()
    n = a.size
    den = np.sqrt((a @ a) * (b @ b))
    if den == 0:
        return np.zeros(lags.size)
    lags = np.asarray(lags, int)
    if lags.size > FFT_LAGS:      # many lags (a dead-time search): all of them by one FFT,
        size = 1 << int(2 * n - 1).bit_length()          # O(n log n) instead of O(n·lags)
        c = np.fft.irfft(np.fft.rfft(a, size) * np.conj(np.fft.rfft(b, size)), size)
        return c[lags % size] / den                      # c[k] = Σ a(j + k)·b(j), k < 0 wraps
    out = np.empty(lags.size)
    for i, k in enumerate(lags):
        if k >= 0:
            out[i] = a[k:] @ b[: n - k]
        else:
            out[i] = a[: n + k] @ b[-k:]
    return out / den


def autocorrelation_test(e: np.ndarray, max_lag: int = 25) -> dict[str, Any]:
    """Whiteness of ``e``: ρ_k for k = 1..max_lag, the 99 % band and a χ² p-value."""
    from heli_id.solvers.distributions import chi2_sf

    e = np.asarray(e, float)
    n = e.size
    m = int(max(1, min(max_lag, n // 4)))
    lags = np.arange(1, m + 1)
    rho = xcorr(e, e, lags)
    band = Z99 / np.sqrt(n)
    q = float(n * np.sum(rho ** 2))
    p = chi2_sf(m, q)
    outside = int(np.sum(np.abs(rho) > band))
    out = {"lags": lags.tolist(), "rho": rho.tolist(), "band99": float(band),
           "outside": outside, "q": q, "p_value": p, "white": bool(p > 0.01)}
    return {**out, **figure_lags(e)}


FIGURE_POINTS = 400    # lags drawn at most (a long correlation: every k-th lag)


def figure_lags(e: np.ndarray) -> dict[str, Any]:
    """The autocorrelation a report draws: from lag 1 to twice the residuals' correlation
    length (at least 25 lags, at most a quarter of the record), so that the figure shows where
    it falls inside the band, whatever the sample rate; ``correlation_length`` [samples]."""
    from heli_id.solvers.uncertainty import correlation_length

    n = e.size
    ell = correlation_length(e)
    top = int(max(1, min(max(25, 2 * ell), n // 4)))
    step = max(1, int(np.ceil(top / FIGURE_POINTS)))
    lags = np.arange(1, top + 1, step)
    return {"correlation_length": int(ell), "figure_lags": lags.tolist(),
            "figure_rho": xcorr(e, e, lags).tolist()}


def cross_correlation_test(u: np.ndarray, e: np.ndarray, max_lag: int = 25) -> dict[str, Any]:
    """Correlation of residuals e(k) with inputs u(k − τ), τ = −max_lag..max_lag."""
    u = np.asarray(u, float)
    e = np.asarray(e, float)
    n = e.size
    m = int(max(1, min(max_lag, n // 4)))
    lags = np.arange(-m, m + 1)
    from heli_id.solvers.distributions import chi2_sf

    r = xcorr(e, u, lags)
    band = Z99 / np.sqrt(n)
    outside = int(np.sum(np.abs(r) > band))
    # When e is white and independent of u, √N·r is asymptotically normal with covariance
    # the input's autocorrelation matrix R_u (Ljung §16.6): ζ = N·rᵀR_u⁻¹r is χ²(2m+1).
    # (A coloured input correlates neighbouring lags: N·Σr² alone would over-reject.)
    ru = xcorr(u, u, np.arange(lags.size))
    Ru = ru[np.abs(np.subtract.outer(np.arange(ru.size), np.arange(ru.size)))]   # Toeplitz
    sol = np.linalg.lstsq(Ru, r, rcond=1e-10)[0]
    q = float(n * r @ sol)
    rank = int(np.linalg.matrix_rank(Ru, tol=1e-10 * max(1.0, np.abs(Ru).max())))
    p = chi2_sf(max(rank, 1), q)
    return {"lags": lags.tolist(), "r": r.tolist(), "band99": float(band), "outside": outside,
            "q": q, "p_value": p, "independent": bool(p > 0.01)}


def residual_report(e: np.ndarray, u: np.ndarray | None = None, max_lag: int = 25) -> dict[str, Any]:
    """The residual diagnostics of a fit, with a warning when far from white."""
    out: dict[str, Any] = {"autocorrelation": autocorrelation_test(e, max_lag)}
    warn = []
    if not out["autocorrelation"]["white"]:
        warn.append("residuals are far from white (p = %.2g): the model structure may be off"
                    % out["autocorrelation"]["p_value"])
    if u is not None:
        out["cross_correlation"] = cross_correlation_test(u, e, max_lag)
        if not out["cross_correlation"]["independent"]:
            warn.append("residuals correlate with the input beyond the 99 % band")
    out["warnings"] = warn
    return out


class Trace(NamedTuple):
    """One record of a simulation fit: times, measured and simulated output, the input the
    residuals are tested against (None: no cross-correlation test), and a label."""

    t: np.ndarray
    y: np.ndarray
    yhat: np.ndarray
    u: np.ndarray | None = None
    label: str = ""


@dataclass
class SimulationCheck:
    """Fit % per record (simulation) and the residual tests over all records."""

    fit_percent: list[float]
    tests: dict[str, Any]
    warnings: list[str] = field(default_factory=list)

    def diagnostics(self) -> dict[str, Any]:
        ac = self.tests["autocorrelation"]
        d = {"fit_percent_records": list(self.fit_percent),
             "fit_percent": float(np.mean(self.fit_percent)),
             "fit_percent_kind": "simulation",
             "residual_whiteness_p": ac["p_value"],
             "residual_acf_outside_99": ac["outside"]}
        if "cross_correlation" in self.tests:
            d["input_residual_p"] = self.tests["cross_correlation"]["p_value"]
        return d


def check_simulation(traces: Sequence[Trace], max_lag: int = 25, unit: str = "") -> SimulationCheck:
    """Fit % of every trace and the residual tests of all residuals together; a warning per
    trace whose measured output rests where the model moves it (:mod:`heli_id.solvers.rests`;
    ``unit``: the output's)."""
    from heli_id.solvers.rests import held_warning

    fps = [fit_percent(tr.y, tr.yhat) for tr in traces]
    e = np.concatenate([tr.y - tr.yhat for tr in traces])
    u = (np.concatenate([tr.u for tr in traces]) if all(tr.u is not None for tr in traces)
         else None)
    if u is not None and np.ptp(u) == 0:
        u = None
    rr = residual_report(e, u, max_lag)
    held = [(tr.label, held_warning(tr.t, tr.y, tr.yhat, unit)) for tr in traces]
    held = [f"{label}: {w}" if label and len(traces) > 1 else w for label, w in held if w]
    return SimulationCheck(fps, rr, list(rr["warnings"]) + held)


def prewhitened(u: np.ndarray, e: np.ndarray, order: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """u and e filtered by the inverse of an AR(order) model of u (least squares): the input
    made white, so that a cross-correlation peak marks a lag rather than the input's own
    memory (a step or a slow input correlates with everything; Ljung §16.6)."""
    from heli_id.solvers.recursion import lfilter

    u0, e0 = u - u.mean(), e - e.mean()
    order = int(max(1, min(order, u.size // 20)))
    X = np.column_stack([u0[order - j - 1:u0.size - j - 1] for j in range(order)])
    a = np.linalg.lstsq(X, u0[order:], rcond=None)[0]
    A = np.r_[1.0, -a]
    return lfilter(A, [1.0], u0)[order:], lfilter(A, [1.0], e0)[order:]


def residual_input_lag(e: np.ndarray, u: np.ndarray, beyond: int,
                       max_lag: int | None = None) -> tuple[int, float, float] | None:
    """The lag k > ``beyond`` + 1 (samples, input leading) at which the residuals' correlation
    with the prewhitened input u(t − k) peaks, when that peak lies outside the 99 % band of
    the largest of the m + 1 lags searched, is
    the largest over every lag 0 … max_lag and not the last of them (a trend, not a lag): a
    dead time the model lacks shows there. (k, r, band), else None."""
    e, u = np.asarray(e, float), np.asarray(u, float)
    if np.ptp(u) == 0 or e.size < 40:
        return None
    uf, ef = prewhitened(u, e)
    n = ef.size
    m = int(min(n // 4, max_lag if max_lag is not None else max(50, n // 10)))
    if m <= beyond + 2:
        return None
    from heli_id.solvers.distributions import normal_ppf

    r = xcorr(ef, uf, np.arange(0, m + 1))
    # the 99 % band of the largest of m + 1 correlations (Bonferroni): the band of one lag
    # would be crossed somewhere by chance in most records when hundreds of lags are searched
    band = float(normal_ppf(1 - 0.01 / (2 * (m + 1)))) / np.sqrt(n)
    k = int(np.argmax(np.abs(r)))
    if beyond + 1 < k < m and abs(r[k]) > band:
        return k, float(r[k]), float(band)
    return None


# ------------------------------------------------------------ one output, every input
# One rule for every multi-input simulation fit (grey-box, state space) and its validation:
# each output's residuals (all records together) tested for whiteness and against **every**
# input that moves (the joint cross-correlation test), one p-value per input, each verdict
# and warning naming its input. An output driven by several inputs (the Quanser 3-DOF's
# elevation by the sum of its motors, Fs, though it may correlate more with the difference,
# Fd) is not judged by one input, however chosen. The figures show the cross-correlation with
# the input whose test is the most significant.

@dataclass(kw_only=True)
class OutputResiduals:
    check: SimulationCheck      # fit %, whiteness, rests; its cross-correlation: figure_input's
    tests: dict                 # whiteness_p, correlation_length_samples, input_residual_p
    warnings: list[str]
    figure_input: str


def output_residuals(traces: Sequence[Trace], inputs: Sequence[np.ndarray],
                     names: Sequence[str], unit: str = "") -> OutputResiduals:
    """One output's tests over ``traces`` (their ``u`` unused), ``inputs[k]`` the k-th
    trace's input matrix (samples × inputs, columns ``names``); a constant input is not
    tested (it excites nothing)."""
    plain = [tr._replace(u=None) for tr in traces]
    base = check_simulation(plain, unit=unit)
    e = np.concatenate([tr.y - tr.yhat for tr in plain])
    cross = {}
    for i, name in enumerate(names):
        u = np.concatenate([np.asarray(U)[:, i] for U in inputs])
        if u.size == e.size and np.ptp(u) > 0:
            cross[name] = cross_correlation_test(u, e)
    ac = base.tests["autocorrelation"]
    tests = {"whiteness_p": ac["p_value"]}
    if "correlation_length" in ac:
        tests["correlation_length_samples"] = ac["correlation_length"]
    warnings = list(base.warnings)
    figure_input = names[0] if names else "input"
    checks = dict(base.tests)
    if cross:
        tests["input_residual_p"] = {n: c["p_value"] for n, c in cross.items()}
        warnings += [f"residuals correlate with the input beyond the 99 % band: with {n} "
                     f"(p = {c['p_value']:.2g})" for n, c in cross.items() if not c["independent"]]
        figure_input = min(cross, key=lambda n: cross[n]["p_value"])
        checks["cross_correlation"] = cross[figure_input]
    return OutputResiduals(check=SimulationCheck(base.fit_percent, checks, warnings),
                           tests=tests, warnings=warnings, figure_input=figure_input)
