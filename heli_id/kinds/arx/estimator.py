"""ARX identification (CE150 manual 3.11), written from the definitions.

    y(k) + a1·y(k−1) + … + a_na·y(k−na) = Σ_j [b_j1·u_j(k−nk_j) + … + b_j,nb_j·u_j(k−nk_j−nb_j+1)] + e(k)

Least squares on a vectorised regressor (each column one lagged slice of the data, no Python
loop over samples), solved by the SVD of the column-scaled regressor (the normal equations are
never formed); covariance s²·(ΦᵀΦ)⁻¹ from the same factors, or the Newey-West sandwich when the
residuals are not white (:func:`heli_id.solvers.uncertainty.robust_covariance`).
MISO directly; MIMO as one MISO model per output.

Validation: one-step prediction ŷ(k|k−1) = φ(k)ᵀθ, and simulation (the model driven by the
inputs only, its own past outputs fed back; initial conditions from the first samples); fit %
of both, labelled. Poles: the roots of A(z); continuous equivalents s = ln(z)/Ts.
Order selection: loss V = ‖e‖²/N, AIC = N·ln V + 2d, FPE = V·(1 + d/N)/(1 − d/N).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.solvers.identifiability import Identifiability
from heli_id.solvers.result import FitResult


def arx_regressor(y: np.ndarray, U: np.ndarray, na: int, nb: Sequence[int], nk: Sequence[int]):
    """(Φ, Y): rows k = n0 … N−1, columns −y(k−1)…−y(k−na), then u_j(k−nk_j−i), i < nb_j."""
    y = np.asarray(y, float)
    U = np.asarray(U, float).reshape(y.size, -1)
    N = y.size
    n0 = max([na] + [nk[j] + nb[j] - 1 for j in range(U.shape[1])] + [1])
    if N - n0 < 2:
        raise InputError(f"ARX: {N} samples are too few for na={na}, nb={list(nb)}, nk={list(nk)}")
    cols = [-y[n0 - l:N - l] for l in range(1, na + 1)]
    for j in range(U.shape[1]):
        for i in range(nb[j]):
            lag = nk[j] + i
            cols.append(U[n0 - lag:N - lag, j])
    Phi = np.empty((N - n0, len(cols)))
    for c, col in enumerate(cols):
        Phi[:, c] = col
    return Phi, y[n0:]


def _solve(Phi: np.ndarray, Y: np.ndarray):
    """θ, (ΦᵀΦ)⁻¹, the condition number and the singular values of the column-scaled problem,
    all from the SVD of Φ·D⁻¹ (columns of unit norm): the normal equations are never formed,
    so the condition number is not squared; a direction the regressor does not see gets an
    infinite variance."""
    from heli_id.solvers.result import scaled_svd

    U, sv, Vt, d, keep, touched = scaled_svd(Phi)
    M = (Vt[keep].T / sv[keep]) / d[:, None]          # Φ⁺ = M·U_keepᵀ
    theta = M @ (U[:, keep].T @ Y)
    Ginv = M @ M.T
    Ginv[np.ix_(touched, touched)] = np.inf
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
    return theta, Ginv, cond, sv


@dataclass
class ArxModel:
    output: str
    inputs: list[str]
    na: int
    nb: list[int]
    nk: list[int]
    Ts: float
    theta: np.ndarray
    fit: FitResult
    names: list[str] = field(default_factory=list)
    # an IV fit's (score rows z_k·e_k, map of their long-run covariance to θ's): its sandwich
    scores: tuple | None = field(default=None, repr=False)

    @property
    def A(self) -> np.ndarray:
        return np.r_[1.0, self.theta[: self.na]]

    def b_slice(self, j: int) -> slice:
        """Where input j's b coefficients sit in θ (and in the fit's standard errors)."""
        start = self.na + sum(self.nb[:j])
        return slice(start, start + self.nb[j])

    def B(self, j: int) -> np.ndarray:
        """Numerator of input j in powers of z⁻¹ from z⁻⁰ (leading nk_j zeros)."""
        return np.r_[np.zeros(self.nk[j]), self.theta[self.b_slice(j)]]

    def poles(self) -> np.ndarray:
        return np.roots(self.A) if self.na else np.array([])

    def poles_continuous(self) -> np.ndarray:
        z = self.poles().astype(complex)
        return np.log(z) / self.Ts

    def predict(self, y, U) -> np.ndarray:
        """One-step prediction ŷ(k|k−1) (first n0 samples: the data)."""
        Phi, _ = arx_regressor(y, U, self.na, self.nb, self.nk)
        out = np.array(y, float)
        out[y.size - Phi.shape[0]:] = Phi @ self.theta
        return out

    def simulate(self, y, U) -> np.ndarray:
        """Simulation from the inputs; the first n0 outputs of the data start it."""
        from heli_id.solvers.recursion import lfilter, lfiltic

        y = np.asarray(y, float)
        U = np.asarray(U, float).reshape(y.size, -1)
        n0 = max([self.na] + [self.nk[j] + self.nb[j] - 1 for j in range(U.shape[1])] + [1])
        # y = Σ_j B_j/A·u_j + initial-condition response; done as one recursion
        x = np.zeros(y.size)
        for j in range(U.shape[1]):
            x += np.convolve(U[:, j], self.B(j))[:y.size]
        zi = lfiltic([1.0], self.A, y[:n0][::-1], x[:n0][::-1])
        out = np.empty_like(y)
        out[:n0] = y[:n0]
        out[n0:], _ = lfilter([1.0], self.A, x[n0:], zi=zi)
        return out


def fit_arx_ls(y, U, na: int, nb: Sequence[int], nk: Sequence[int], names=None) -> FitResult:
    """Least-squares ARX estimate as a :class:`FitResult` (see the module docstring)."""
    Phi, Y = arx_regressor(y, U, na, nb, nk)
    n, p = Phi.shape
    if n <= p:
        raise FitError(f"ARX: {n} equations for {p} parameters")
    theta, Ginv, cond, sv = _solve(Phi, Y)
    r = Y - Phi @ theta
    ssr = float(r @ r)
    dof = n - p
    cov = Ginv * (ssr / dof)
    names = names or [f"theta{i}" for i in range(p)]
    return _arx_result(names, theta, cov, r, cond, sv, "ARX least squares", jacobian=Phi)


def _arx_result(names, theta, cov, r, cond: float, sv, method: str,
                jacobian=None) -> FitResult:
    """The :class:`FitResult` of a linear ARX estimate with covariance ``cov`` and the
    column-scaled problem's condition number and singular values."""
    n, p = r.size, len(names)
    warns, nulls = [], []
    if cond > 1e8:
        warns.append(f"the regressor is nearly collinear (condition {cond:.3g}): lower the order "
                     "or excite the system more")
        nulls.append({n_: 1.0 for n_ in names})
    ident = Identifiability(cond, np.asarray(sv, float), nulls, warns)
    ssr = float(r @ r)
    return FitResult(names=list(names), values=theta,
                     stderr=np.sqrt(np.clip(np.diag(cov), 0, None)), covariance=cov,
                     units=["1"] * p, residuals=r, n_obs=n, dof=n - p, ssr=ssr,
                     identifiability=ident, method=method, jacobian=jacobian)


def coefficient_names(output: str, inputs: Sequence[str], na: int, nb: Sequence[int]) -> list[str]:
    names = [f"arx_{output}_a{i}" for i in range(1, na + 1)]
    for j, u in enumerate(inputs):
        names += [f"arx_{output}_b{i}_{u}" for i in range(1, nb[j] + 1)]
    return names


def fit_arx(y, U, output: str, inputs: Sequence[str], na: int, nb: Sequence[int],
            nk: Sequence[int], Ts: float) -> ArxModel:
    names = coefficient_names(output, inputs, na, nb)
    fit = fit_arx_ls(y, U, na, nb, nk, names)
    return ArxModel(output, list(inputs), na, list(nb), list(nk), Ts, fit.values, fit, names)


def coefficient_units(out_unit: str, in_units: Sequence[str], na: int,
                      nb: Sequence[int]) -> list[str]:
    """The unit of each coefficient of :func:`coefficient_names`: A's are dimensionless, an
    input's b's the output's unit per the input's (y = b·u)."""
    from heli_id.kinds.bode import gain_unit

    return ["1"] * na + [gain_unit(out_unit, u) for j, u in enumerate(in_units)
                         for _ in range(nb[j])]


def coefficient_parameters(m: ArxModel, units: dict, experiment: str) -> dict:
    """The model's coefficients as parameters (value, standard error, unit; ``units``: each
    signal's unit)."""
    from heli_id.io.params import Parameter

    cu = coefficient_units(units.get(m.output, ""), [units.get(u, "") for u in m.inputs],
                           m.na, m.nb)
    return {n: Parameter(float(v), c, float(s), experiment)
            for n, v, s, c in zip(m.names, m.theta, m.fit.stderr, cu)}


def polynomial_matrices(m: ArxModel, units: dict) -> dict:
    """``arx_A_Y`` (unit 1) and each input's ``arx_B_Y_U`` (Y's unit per U's)."""
    from heli_id.kinds.bode import gain_unit

    out = {f"arx_A_{m.output}": {"value": m.A.tolist(), "unit": "1"}}
    for k, u in enumerate(m.inputs):
        out[f"arx_B_{m.output}_{u}"] = {"value": m.B(k).tolist(), "unit": gain_unit(
            units.get(m.output, ""), units.get(u, ""))}
    return out


def static_gains(m: ArxModel, out: str, inputs, units: dict) -> tuple[dict, list[str]]:
    """B_j(1)/A(1) per input as {value, stderr, unit}, the standard error by the delta method
    over the coefficients' covariance (∂g/∂b_i = 1/A(1), ∂g/∂a_i = −g/A(1)); a warning for an
    input whose every b coefficient lies within two standard errors of zero, or whose gain
    does (its effect, or the gain's sign, is not resolved)."""
    from heli_id.kinds.bode import gain_unit

    gains, warns = {}, []
    A1 = float(np.sum(m.A))
    for k, u in enumerate(inputs):
        sl = m.b_slice(k)
        b, sb = m.theta[sl], m.fit.stderr[sl]
        unit = gain_unit(units.get(out, ""), units.get(u, ""))
        with np.errstate(divide="ignore", invalid="ignore"):
            g = float(np.sum(b) / A1)
            idx = np.r_[np.arange(m.na), np.arange(sl.start, sl.stop)]
            grad = np.r_[np.full(m.na, -g / A1), np.full(sl.stop - sl.start, 1.0 / A1)]
            var = float(grad @ m.fit.covariance[np.ix_(idx, idx)] @ grad)
        se = float(np.sqrt(var)) if np.isfinite(var) and var >= 0 else float("inf")
        gains[u] = {"value": g, "stderr": se, "unit": unit}
        said = f"{g:.3g} ± {se:.2g} {unit}"
        if np.all(np.abs(b) < 2 * sb):
            warns.append(f"{out}: every b coefficient of {u} lies within 2 standard errors of "
                         f"zero: the effect of {u} (static gain {said}, even its sign) is not "
                         f"resolved; fit a window where {u} drives {out} (--t-start/--t-end), "
                         "or fit tf")
        elif not abs(g) >= 2 * se:
            warns.append(f"{out}: the static gain of {out}/{u} ({said}) lies within 2 standard "
                         "errors of zero: the record does not resolve it, nor its sign (A(1) "
                         f"= {A1:.3g} is near 0, or {u} hardly moves about its operating "
                         f"point); fit a window where {u} drives {out} over a range "
                         "(--t-start/--t-end), or fit tf")
    return gains, warns


MAX_ORDER = 100         # na, nb, nk: past it an ARX model is a filter, not a rig's dynamics


def parse_range(text: str | int, what: str, low: int = 0, why: str = "") -> list[int]:
    """``3`` or ``1:6`` (inclusive), within ``low`` to :data:`MAX_ORDER` (``why``: the reason
    for ``low``, said in the refusal)."""
    s = str(text).strip()
    try:
        if ":" in s:
            a, b = (int(x) for x in s.split(":", 1))
        else:
            a = b = int(s)
        if not low <= a <= b <= MAX_ORDER:
            raise ValueError
        return list(range(a, b + 1))
    except ValueError:
        raise InputError(f"--{what} {text!r}: give an order N or a range A:B, from {low} to "
                         f"{MAX_ORDER}{why}") from None


def order_table(y, U, na_r, nb_r, nk_r, inputs) -> list[dict[str, Any]]:
    rows = []
    for na in na_r:
        for nb in nb_r:
            for nk in nk_r:
                try:
                    f = fit_arx_ls(y, U, na, [nb] * len(inputs), [nk] * len(inputs))
                except (FitError, InputError):
                    continue
                N, d = f.n_obs, len(f.names)
                V = f.ssr / N
                A = np.r_[1.0, f.values[:na]]
                stable = bool(np.all(np.abs(np.roots(A)) < 1.0)) if na else True
                rows.append({"na": na, "nb": nb, "nk": nk, "d": d, "loss": V, "stable": stable,
                             "aic": f.aic,
                             "fpe": float(V * (1 + d / N) / (1 - d / N))})
    return rows


# ------------------------------------------------------------------ raw logs
def downsample(x: np.ndarray, q: int) -> np.ndarray:
    """Every q-th sample after a zero-phase low-pass (FIR, Hamming, 20q + 1 taps, cut-off at
    the new Nyquist frequency), the record's ends extended by their own values rather than by
    zeros: a zero-padded filter invents a transient at both ends of a raw log."""
    if q <= 1:
        return np.asarray(x, float)
    x = np.asarray(x, float)
    m = np.arange(20 * q + 1) - 10 * q               # firwin(20q + 1, 1/q, window="hamming")
    h = np.sinc(m / q) / q * np.hamming(m.size)
    h /= h.sum()
    # resample_poly(x, 1, q, window=h, padtype="edge"): y_k = Σ_m h_m x(qk + 10q − m)
    xp = np.r_[np.full(10 * q, x[0]), x, np.full(11 * q, x[-1])]
    windows = np.lib.stride_tricks.sliding_window_view(xp, h.size)[:-(-x.size // q) * q:q]
    return windows @ h[::-1]


def continuous_bandwidth(m: "ArxModel", level: float = 0.03) -> float:
    """ω [rad/s] where the continuous equivalent of an ARX model (poles ln z/Ts, its static
    gain) falls to ``level`` of its peak magnitude (chapter 4's Bode rule)."""
    s = m.poles_continuous()
    w = np.geomspace(1e-4, 1e4, 4000) * max(float(np.abs(s).min()), 1e-9)
    mag = np.abs(np.prod(-s) / np.prod([1j * w - p for p in s], axis=0))
    k = int(np.argmax(mag))
    after = np.flatnonzero(mag[k:] <= level * mag[k])
    return float(w[k + after[0]]) if after.size else float(w[-1])


def decimation_auto(u: np.ndarray, y: np.ndarray, T: float, level: float = 0.03,
                    min_samples: int = 60) -> tuple[int, dict[str, Any]]:
    """The decimation of chapter 4's Bode rule on a first estimate: (1) q₀ from the record's
    spectrum (the output's amplitude spectrum falls to 3 % of its peak at ω_N, q₀·T = π/ω_N);
    (2) ARX(2, 2, 1) on the block-mean copy at q₀, its continuous equivalent; (3) where that
    falls to 3 % of its peak is ω_N, Ts = π/ω_N, q = Ts/T, at most n/``min_samples``."""
    from heli_id.solvers.signals.decimation import block_means, decimation_factor
    from heli_id.kinds.tf import output_bandwidth

    qmax = max(1, y.size // min_samples)
    q0 = decimation_factor(output_bandwidth(y, T, level), T, qmax)
    yb, ub = block_means(y, q0), block_means(u, q0)
    info: dict[str, Any] = {"rule": "Bode magnitude at 3 % of its peak (chapter 4) on a first "
                                    "ARX(2,2,1) estimate", "q_spectrum": q0, "max_q": qmax}
    try:
        first = fit_arx(yb - yb.mean(), (ub - ub.mean())[:, None], "y", ["u"], 2, [2], [1], q0 * T)
        wN = continuous_bandwidth(first, level)
    except (FitError, InputError, np.linalg.LinAlgError, ValueError):
        wN = np.pi / (q0 * T)
    q = decimation_factor(wN, T, qmax)
    info.update({"omega_N_rad_s": wN, "Ts_rule_s": float(np.pi / wN), "q": q,
                 "Ts_s": q * T, "capped": bool(q == qmax and np.pi / (wN * T) >= qmax + 1)})
    return q, info


def fit_arx_iv(y, U, output: str, inputs: Sequence[str], na: int, nb: Sequence[int],
               nk: Sequence[int], Ts: float, iterations: int = 8) -> ArxModel:
    """Instrumental variables: the regressors' past outputs replaced by the noise-free
    simulation of the previous estimate, all of it prefiltered by 1/Â (the refined IV of
    Young; consistent under output noise, where least squares is biased). Starts from least
    squares; the covariance is s²·(ZᵀΦ)⁻¹ZᵀZ(ΦᵀZ)⁻¹ at the last iterate."""
    from heli_id.solvers.recursion import lfilter

    y = np.asarray(y, float)
    U = np.asarray(U, float).reshape(y.size, -1)
    m = fit_arx(y, U, output, inputs, na, nb, nk, Ts)
    A, theta = m.A, m.theta
    for _ in range(iterations):
        x = sum(lfilter(ArxModel(output, list(inputs), na, list(nb), list(nk), Ts, theta,
                                 m.fit).B(j), A, U[:, j]) for j in range(U.shape[1]))
        yf, xf = lfilter([1.0], A, y), lfilter([1.0], A, x)
        Uf = np.column_stack([lfilter([1.0], A, U[:, j]) for j in range(U.shape[1])])
        Phi, Y = arx_regressor(yf, Uf, na, nb, nk)
        Z, _ = arx_regressor(xf, Uf, na, nb, nk)
        new = np.linalg.lstsq(Z.T @ Phi, Z.T @ Y, rcond=None)[0]
        if not np.all(np.isfinite(new)) or np.any(np.abs(np.roots(np.r_[1.0, new[:na]])) >= 1):
            break                   # the prefilter must stay stable: keep the last good one
        theta, A = new, np.r_[1.0, new[:na]]
    x = sum(lfilter(ArxModel(output, list(inputs), na, list(nb), list(nk), Ts, theta,
                             m.fit).B(j), A, U[:, j]) for j in range(U.shape[1]))
    Phi, Y = arx_regressor(y, U, na, nb, nk)
    Z, _ = arx_regressor(x, U, na, nb, nk)
    r = Y - Phi @ theta
    n, p = Phi.shape
    s2 = float(r @ r) / (n - p)
    G = np.linalg.pinv(Z.T @ Phi)
    cov = s2 * G @ (Z.T @ Z) @ G.T
    names = coefficient_names(output, inputs, na, nb)
    # the IV estimate solves (ZᵀΦ)·θ = ZᵀY: its conditioning is that of the column-scaled
    # ZᵀΦ, said as the least-squares one is (square roots: ZᵀΦ plays ΦᵀΦ's part)
    dz, dp = (np.where(v > 0, v, 1.0) for v in (np.linalg.norm(Z, axis=0),
                                                np.linalg.norm(Phi, axis=0)))
    sv = np.sqrt(np.linalg.svd((Z / dz).T @ (Phi / dp), compute_uv=False))
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    fit = _arx_result(m.fit.names, theta, cov, r, cond, sv,
                      "ARX instrumental variables (refined, prefiltered by 1/A)")
    return ArxModel(output, list(inputs), na, list(nb), list(nk), Ts, theta, fit, names,
                    scores=(Z * r[:, None], lambda S: G @ S @ G.T))
