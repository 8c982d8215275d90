"""Continuous-time transfer functions by output error (``heli-id fit tf``).

Model
-----
    Y(s) = B(s)/A(s) · e^(−sτ) U(s) + C(s)/A(s) [+ d],
    A(s) = s^N + a_1 s^(N−1) + … + a_N,   B(s) = b_0 s^M + … + b_M   (M < N),

sampled at t_k = t_0 + kT with the input held between samples (zero-order hold), τ ≥ 0 an input
delay, C(s) of degree < N the initial-condition polynomial (``x0 = "estimate"``: every initial
state of every realisation of B/A gives a free response L⁻¹{C/A} for some C, and conversely), d
an optional constant output offset. The cost is the output (simulation) error ‖y − ŷ‖², ŷ the
noise-free simulation, as MATLAB's ``tfest`` minimises it; fit % = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖).

Exact ZOH simulation
--------------------
Controllable canonical form of 1/A: z = (ξ, ξ', …, ξ^(N−1)), ż = A_c z + e_N u(t − τ). With
τ = (d + f)T (d integer, 0 ≤ f < 1), one period is exactly z_{k+1} = Φ z_k + Γ_0 u_{k−d} +
Γ_1 u_{k−d−1} (blocks of matrix exponentials of [[A_c, e_N], [0, 0]]). The sampled ξ^(m) are the
states of that recursion, run as such (:mod:`heli_id.solvers.recursion`: O(n) in C, or
blocked matrix products): Φ carries the exact poles, so the sampled states keep 1e-13 … 1e-11
relative where direct-form filtering by N_m(z)/D(z), D(z) = Π(1 − e^(p_i T) z⁻¹), loses ~1e-9 at
100 Hz and ~1e-5 at 1 kHz on a 4th-order CE150-like model. The free responses' basis (impulse
responses of z^(−j)/D) runs through the same recursion (:func:`free_basis`).

Separable structure (variable projection; Golub & Pereyra 1973)
---------------------------------------------------------------
For fixed A (and τ) the simulated output is linear in (b, c, d): ŷ = Ψ(a)β, Ψ = [ξ^(M) … ξ^(0)
| f_0 … f_(N−1) | 1], f_j a basis of the sampled free responses (impulse responses of
z^(−j)/D). So V(a) = min_β ‖y − Ψ(a)β‖² is the exact profile of the cost over the N
denominator coefficients: b and x0 need no starting values and the nonlinear search runs over N
numbers. The denominator is searched as A = Π(s² + e^(θ₁)s + e^(θ₂)) [· (s + e^(θ))], always
stable, smooth across the real/complex boundary and scale-free; a final polish runs on the raw
coefficients, where the covariance is computed.

Starts and the global search
----------------------------
From the data: the decimation q of chapter 4's rule applied to the record (the output's
amplitude spectrum falls to 3 % of its peak at ω_N, q·T = π/ω_N); ARX(N, M + 1) on block-mean
copies at q and q/4 (continuous poles ln z/(qT)); and SRIVC, the simplified refined
instrumental-variable method for continuous-time models (Young & Jakeman 1980; Garnier, Wang &
Young 2008), at the full rate from the ARX start, whose fixed point is the output-error optimum
for white noise. Then a deterministic multi-start: every factor of A swept over a data-derived
(ω_n, ζ) grid (ω_n log-spaced from a tenth of a cycle per record to the Nyquist frequency, plus
the peaks of the empirical transfer function; ζ from 0.02 to 10, real pairs included), V
evaluated at each grid point and local Levenberg-Marquardt searches started from the lowest
grid minima (the full product grid for N ≤ 2; factor by factor beyond, which on the CE150's
and the lab logs' third-order fits reaches the same optimum as the full grid at a twentieth of
its evaluations). A grid's costs are computed as one batch (:mod:`heli_id.kinds.tf.grid`).
On a record of more than :data:`START_ROWS` samples the starts, the grid and their local
searches use the cost on every e-th sample only (:func:`on_rows`: the exact simulation at those
samples, not a decimated record), and the best distinct optima found there are searched again
on every sample.

The local searches are the project's Levenberg-Marquardt (:mod:`heli_id.solvers.lm`) on
forward differences (central ones in the delay search), the linear solves QR of the column-scaled
Ψ; nothing here imports scipy (``scipy.signal`` and ``scipy.optimize`` alone take seconds to
import, more than a small fit's numbers).

Covariance: s²·(JᵀJ)⁻¹ with J = ∂ŷ/∂(a, b, c, d[, τ]) (central differences in a and τ, the
exact columns Ψ for the linear ones), through :func:`heli_id.solvers.result.build_result`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from heli_id.errors import FitError
from heli_id.solvers.lm import Search, least_squares_fd
from heli_id.solvers.result import FitResult, build_result
from heli_id.kinds.tf.grid import costs as grid_costs

from heli_id.kinds.tf.zoh import (ZETAS, companion, den_from_theta, expm_small,  # noqa: F401
                                  foh_filter_states, free_basis, quad_theta, regressors,
                                  sampled_states, srivc, state_blocks, theta_from_den,
                                  theta_from_poles, zoh_blocks)


# ------------------------------------------------------------------------- projection
@dataclass(frozen=True)
class Setup:
    """What a fit is of: the record, the orders and the nuisance terms."""

    u: np.ndarray
    y: np.ndarray
    T: float
    N: int
    M: int
    x0: str = "estimate"         # estimate | zero
    offset: bool = False
    delay: float = 0.0
    every: int = 1               # the cost on samples 0, e, 2e, … only (y holds those)

    def psi(self, A, delay: float | None = None) -> np.ndarray:
        return regressors(A, self.u, self.T, self.M, self.x0,
                          self.delay if delay is None else delay, self.offset, self.every)


def solve_linear(Psi, y):
    """Column-scaled least squares: β and the residual. The corrected semi-normal equations
    (Björck 1987: Cholesky of the scaled Gram matrix, one step of refinement on the residual),
    as accurate as QR while the scaled Ψ's condition stays below 10⁶ and reading Ψ five times
    rather than copying and sweeping it; QR of [Ψ/d | y] beyond, an SVD when R is singular."""
    p = Psi.shape[1]
    G = Psi.T @ Psi
    d = np.sqrt(np.diag(G).copy())
    d = np.where(d > 0, d, 1.0)
    try:
        L = np.linalg.cholesky(G / np.outer(d, d))
        ld = np.abs(np.diag(L))
        ok = bool(p) and ld.min() > 1e-6 * ld.max()
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        return _solve_qr(Psi, y, d)

    def normal(v):
        return np.linalg.solve(L.T, np.linalg.solve(L, (Psi.T @ v) / d)) / d
    beta = normal(y)
    r = y - Psi @ beta
    delta = normal(r)
    return beta + delta, r - Psi @ delta


def _solve_qr(Psi, y, d):
    p = Psi.shape[1]
    Ps = Psi / d
    R = np.linalg.qr(np.column_stack([Ps, y]), mode="r")
    diag = np.abs(np.diag(R)[:p])
    if p and diag.min() > np.finfo(float).eps * max(Psi.shape) * diag.max():
        beta = np.linalg.solve(np.triu(R[:p, :p]), R[:p, p]) / d
    else:
        beta = np.linalg.lstsq(Ps, y, rcond=None)[0] / d
    return beta, y - Psi @ beta


def residual(s: Setup, theta, delay: float | None = None) -> np.ndarray:
    """r(θ) of the concentrated cost, or y itself where θ is absurd (|θ| > 60, poles beyond
    10⁴·π/T, a non-finite simulation): the step is then rejected and shrunk."""
    theta = np.asarray(theta, float)
    if np.any(np.abs(theta) > 60):
        return s.y.copy()
    A = den_from_theta(theta)
    if np.max(np.abs(np.roots(A))) > 1e4 * np.pi / s.T:
        return s.y.copy()
    try:
        r = solve_linear(s.psi(A, delay), s.y)[1]
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return s.y.copy()
    return r if np.all(np.isfinite(r)) else s.y.copy()


def cost(s: Setup, theta) -> float:
    r = residual(s, theta)
    return float(np.einsum("i,i->", r, r))     # not BLAS: its threads stall a busy machine


def local_search(s: Setup, theta0, max_nfev: int = 400, delay: float | None = None) -> Search:
    """Levenberg-Marquardt on the N log-factor parameters of the concentrated cost."""
    return least_squares_fd(lambda th: residual(s, th, delay), theta0, rel=1e-6, ftol=1e-12,
                            max_nfev=max_nfev)


def polish(s: Setup, A):
    """A last LM on the raw coefficients a (unconstrained: a pole may cross into the right
    half plane here, and is then refused), in units of |a_i| + 10⁻³·ω^i about the start."""
    A = np.asarray(A, float)
    N = len(A) - 1
    # a pole at the origin must still be free to move: the slowest frequency the record shows
    w = max(abs(np.roots(A)).max(), 2 * np.pi / (s.u.size * s.T))
    sc = np.abs(A[1:]) + 1e-3 * w ** np.arange(1, N + 1)

    def coeffs(p):
        return np.r_[1.0, A[1:] + (p - 1.0) * sc]
    res = least_squares_fd(lambda p: solve_linear(s.psi(coeffs(p)), s.y)[1], np.ones(N),
                           rel=1e-6, ftol=1e-14, max_nfev=400, central=True)
    return coeffs(res.x), int(res.nfev)


# ------------------------------------------------------------------------- starts
def output_bandwidth(y, T: float, level: float = 0.03) -> float:
    """ω [rad/s] above which the (trend-removed) output's amplitude spectrum stays below
    ``level`` × its peak: chapter 4's rule applied to the record."""
    t = np.arange(y.size)
    yd = y - np.polyval(np.polyfit(t, y, 1), t)
    Y = np.abs(np.fft.rfft(yd * np.hanning(y.size)))
    w = 2 * np.pi * np.fft.rfftfreq(y.size, T)
    Y[0] = 0.0
    k = max(1, y.size // 200)
    Ys = np.convolve(Y, np.ones(k) / k, mode="same")
    above = np.flatnonzero(Ys >= level * Ys.max())
    return float(w[above[-1]]) if above.size else float(np.pi / T)


def choose_decimation(y, T: float, level: float = 0.03, qmax: int = 50) -> int:
    """q with q·T ≈ π/ω_N (Ts = π/ω_N, chapter 4), ω_N the record's 3 % bandwidth."""
    from heli_id.solvers.signals.decimation import decimation_factor

    return decimation_factor(output_bandwidth(y, T, level), T, qmax)


def arx_start(u, y, T: float, N: int, M: int, q: int) -> np.ndarray:
    """ARX(N, M + 1, 1) with an offset on block-mean copies at q; its continuous poles
    s = ln z/(qT) (negative real z → ln|z|, unstable ones mirrored) as a denominator."""
    from heli_id.solvers.signals.decimation import block_means

    yd, ud = block_means(y, q), block_means(u, q)
    n0 = max(N, M + 1)
    cols = [-yd[n0 - lag:yd.size - lag] for lag in range(1, N + 1)]
    cols += [ud[n0 - lag:ud.size - lag] for lag in range(1, M + 2)] + [np.ones(yd.size - n0)]
    th = np.linalg.lstsq(np.column_stack(cols), yd[n0:], rcond=None)[0]
    s = []
    for z in np.roots(np.r_[1.0, th[:N]]).astype(complex):
        if abs(z.imag) < 1e-12 and z.real <= 0:
            s.append(math.log(max(abs(z), 1e-6)) / (q * T))
        else:
            s.append(np.log(z) / (q * T))
    s = np.array(s)
    s = np.where(s.real < 0, s, -np.abs(s.real) - 1e-3 / (q * T) + 1j * s.imag)
    return np.real(np.poly(s))


def etfe_peaks(u, y, T: float, count: int = 2) -> list[float]:
    """Frequencies of the largest peaks of the smoothed |Y/U| where the input has power."""
    n = y.size
    t = np.arange(n)

    def spec(x):
        return np.fft.rfft((x - np.polyval(np.polyfit(t, x, 1), t)) * np.hanning(n))
    Y, U = spec(y), spec(u)
    w = 2 * np.pi * np.fft.rfftfreq(n, T)
    ker = np.ones(max(3, n // 100)) / max(3, n // 100)
    Pyu = np.convolve(np.abs(Y * np.conj(U)), ker, "same")
    Puu = np.convolve(np.abs(U) ** 2, ker, "same")
    ok = Puu >= 1e-4 * Puu.max()
    G = np.where(ok, Pyu / np.maximum(Puu, 1e-300), 0.0)
    idx = [i for i in range(1, G.size - 1) if ok[i] and G[i] > G[i - 1] and G[i] >= G[i + 1]]
    return [float(w[i]) for i in sorted(idx, key=lambda i: -G[i])[:count]]


def frequency_grid(T: float, n: int, peaks=(), per_decade: int = 5) -> np.ndarray:
    """ω_n of the multi-start: a tenth of a cycle per record up to the Nyquist frequency."""
    lo, hi = 0.1 * 2 * np.pi / (n * T), np.pi / T
    k = max(2, int(round(per_decade * math.log10(hi / lo))) + 1)
    return np.unique(np.r_[np.geomspace(lo, hi, k), np.asarray(peaks, float)])


def grid_minima(C: np.ndarray, count: int) -> list[tuple]:
    """The ``count`` lowest discrete local minima of C (full neighbourhood, any dimension)."""
    Cf = np.where(np.isfinite(C), C, np.inf)
    P = np.pad(Cf, 1, constant_values=np.inf)
    low = np.ones(C.shape, bool)
    for off in itertools.product((0, 1, 2), repeat=C.ndim):
        low &= Cf <= P[tuple(slice(o, o + n) for o, n in zip(off, C.shape))]
    low &= np.isfinite(C)
    idx = np.argwhere(low)
    return [tuple(i) for i in idx[np.argsort(Cf[low])][:count]]


# ------------------------------------------------------------------------- global search
@dataclass
class Optimum:
    cost: float
    den: np.ndarray
    start: str
    nfev: int
    every: int = 1               # found on every e-th sample (:func:`on_rows`)


def _slots(N: int) -> list[str]:
    return ["quad"] * (N // 2) + (["real"] if N % 2 else [])


def _factor(kind: str, w: float, z: float) -> list[float]:
    return quad_theta(w, z) if kind == "quad" else [math.log(w)]


def _run(s: Setup, theta0, label: str, optima: list) -> None:
    try:
        res = local_search(s, theta0)
    except (np.linalg.LinAlgError, ValueError):
        return
    optima.append(Optimum(float(2 * res.cost), den_from_theta(res.x), label, int(res.nfev),
                          s.every))


def _full_grid(s: Setup, wgrid, optima, n_local) -> int:
    """N ≤ 2: the product grid of every factor's (ω, ζ); local searches from its minima."""
    slots = _slots(s.N)
    axes = [(range(len(wgrid)), range(len(ZETAS)) if k == "quad" else range(1)) for k in slots]
    shape = tuple(len(r) for pair in axes for r in pair)

    def theta(idx):
        return np.concatenate([_factor(k, wgrid[idx[2 * j]], ZETAS[idx[2 * j + 1]])
                               for j, k in enumerate(slots)])
    C = grid_costs(s, [theta(idx) for idx in np.ndindex(*shape)]).reshape(shape)
    for idx in grid_minima(C, n_local):
        _run(s, theta(idx), f"grid {tuple(int(i) for i in idx)}", optima)
    return C.size


def _factor_sweeps(s: Setup, wgrid, optima, n_local, rounds: int = 2) -> int:
    """N ≥ 3: each factor swept over (ω, ζ) with the others at the incumbent, twice."""
    slots = _slots(s.N)
    if not optima:
        ws = np.geomspace(wgrid[0], wgrid[-1], len(slots) + 2)[1:-1]
        _run(s, np.concatenate([_factor(k, w, 0.5) for k, w in zip(slots, ws)]), "spread",
             optima)
    n = 0
    for rnd in range(rounds):
        before = min(o.cost for o in optima)
        for si, kind in enumerate(slots):
            th = theta_from_den(min(optima, key=lambda o: o.cost).den)
            parts = np.split(th, np.cumsum([2 if k == "quad" else 1 for k in slots])[:-1])
            zs = ZETAS if kind == "quad" else (1.0,)
            shape = (len(wgrid), len(zs))
            C = grid_costs(s, [np.concatenate([*parts[:si], _factor(kind, wgrid[a], zs[b]),
                                               *parts[si + 1:]])
                               for a, b in np.ndindex(*shape)]).reshape(shape)
            n += C.size
            for a, b in grid_minima(C, n_local):
                _run(s, np.concatenate([*parts[:si], _factor(kind, wgrid[a], zs[b]),
                                        *parts[si + 1:]]), f"round {rnd} factor {si}", optima)
        if min(o.cost for o in optima) >= before * (1 - 1e-9):
            break
    return n


#: on a longer record the multi-start looks at about this many samples (:func:`on_rows`)
START_ROWS = 20_000
#: the distinct optima found on those that are searched again on every sample: at most
#: REFINED, each within NEAR of the best cost there (1 % of a sum of ≥ 10 000 squared
#: residuals is 100 residual variances or more: a difference between two models of the
#: record, not the noise of taking every e-th sample)
REFINED, NEAR = 3, 0.01


def on_rows(s: Setup) -> Setup:
    """``s``, or on a record of more than :data:`START_ROWS` samples the same fit's cost on
    every e-th sample (e = ⌈n/START_ROWS⌉): the exact simulation at those samples, computed
    without the others (:func:`heli_id.kinds.tf.zoh.rows_of_states`). A basin of the cost
    over N numbers is as plain in 20 000 residuals as in 200 000; the local searches that
    follow on every sample start next to its optimum."""
    e = -(-s.u.size // START_ROWS)
    return s if e <= 1 else replace(s, y=s.y[::e], every=e)


def global_search(s: Setup, data_starts, n_local: int = 6):
    """The data-driven starts refined, then the deterministic multi-start (module doc), on
    :func:`on_rows`'s samples; on a long record its best :data:`REFINED` distinct optima are
    searched again on every sample. (best optimum, every local optimum, grid evaluations)."""
    c = on_rows(s)
    optima: list[Optimum] = []
    for label, A0 in data_starts:
        _run(c, theta_from_den(A0), label, optima)
    wgrid = frequency_grid(s.T, s.u.size, etfe_peaks(s.u, s.y, s.T))
    n_grid = (_full_grid if s.N <= 2 else _factor_sweeps)(c, wgrid, optima, n_local)
    if c is not s and optima:
        near = [o for o in distinct(optima) if o.cost <= (1 + NEAR) * min(o.cost for o in optima)]
        for o in near[:REFINED]:
            _run(s, theta_from_den(o.den), o.start, optima)
    full = [o for o in optima if o.every == 1]
    if not full:
        raise FitError("tf: no local search converged; try fewer poles or a longer record")
    return min(full, key=lambda o: o.cost), optima, n_grid


# ------------------------------------------------------------------------- the estimator
@dataclass
class TFModel:
    num: np.ndarray              # b_0 … b_M (descending powers of s)
    den: np.ndarray              # 1, a_1 … a_N
    delay: float                 # s
    setup: Setup
    beta: np.ndarray             # all linear coefficients (b, c, d)
    fit: FitResult               # over (a, b, c, d[, τ])
    yhat: np.ndarray
    starts: dict = field(default_factory=dict)
    iterations: dict = field(default_factory=dict)

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        return np.roots(self.num) if self.num.size > 1 else np.zeros(0, complex)


def starts_from_data(s: Setup) -> tuple[list, dict]:
    q = choose_decimation(s.y, s.T)
    starts = [(f"ARX q={qq}", arx_start(s.u, s.y, s.T, s.N, s.M, qq))
              for qq in sorted({q, max(1, q // 4)})]
    info = {"decimation": q}
    try:
        A, k = srivc(s.u, s.y, s.T, s.N, s.M, starts[0][1], s.x0, s.offset)
        starts.append(("SRIVC", A))
        info["srivc_iterations"] = k
    except (np.linalg.LinAlgError, ValueError):
        pass
    return starts, info


def _estimate_delay(s: Setup, A, tau_max: float):
    """τ on the sample grid (each point warm-started from its neighbour and from the no-delay
    optimum), then θ and τ jointly with τ continuous (the fractional-delay ZOH)."""
    prof, th_prev = [], theta_from_den(A)
    for tau in np.arange(0.0, tau_max + 1e-12, s.T):
        r1, r0 = local_search(s, th_prev, delay=tau), local_search(s, theta_from_den(A), delay=tau)
        best = r1 if r1.cost <= r0.cost else r0
        th_prev = best.x
        prof.append((2 * best.cost, tau, best.x))
    _, tau, th = min(prof, key=lambda p: p[0])
    res = least_squares_fd(lambda p: residual(s, p[:-1], max(p[-1], 0.0) * s.T),
                           np.r_[th, min(tau, tau_max) / s.T * (1 - 1e-9)], rel=1e-6,
                           ftol=1e-12, max_nfev=100 * (s.N + 1), central=True,
                           lower=np.r_[np.full(s.N, -np.inf), 0.0],
                           upper=np.r_[np.full(s.N, np.inf), tau_max / s.T])
    return den_from_theta(res.x[:-1]), float(res.x[-1] * s.T), [(float(p[1]), float(p[0]))
                                                                  for p in prof]


def output_jacobian(s: Setup, A, beta, with_delay: bool, rel: float = 1e-5) -> np.ndarray:
    """∂ŷ/∂(a_1 … a_N, β[, τ]): central differences in a (and τ), Ψ for β."""
    A = np.asarray(A, float)
    w = max(np.abs(np.roots(A)).max(), 1e-12)
    cols = []
    for i in range(1, s.N + 1):
        h = rel * max(abs(A[i]), 1e-2 * w ** i)
        Ap, Am = A.copy(), A.copy()
        Ap[i] += h
        Am[i] -= h
        cols.append((s.psi(Ap) @ beta - s.psi(Am) @ beta) / (2 * h))
    J = np.column_stack(cols + [s.psi(A)])
    if with_delay:
        h = 1e-4 * s.T
        lo = max(s.delay - h, 0.0)
        J = np.column_stack([J, (s.psi(A, s.delay + h) @ beta - s.psi(A, lo) @ beta)
                             / (s.delay + h - lo)])
    return J


def fit_tf(u, y, T: float, N: int, M: int, *, x0: str = "estimate", offset: bool = False,
           delay: float | str = 0.0, tau_max: float | None = None, units=None,
           start: dict[int, float] | None = None) -> TFModel:
    """Output-error CT transfer function (see the module docstring). ``delay``: a number [s]
    (fixed) or ``"estimate"``; ``units``: (num units, den units) for the FitResult;
    ``start``: {k: a_k}, a user's denominator start (the others the data's first start's),
    refined first among the starts; the lowest cost is kept, whichever start reached it."""
    if x0 not in ("estimate", "zero"):
        raise ValueError("x0 must be 'estimate' or 'zero'")
    if not 0 <= M < N:
        raise ValueError(f"need 0 ≤ M < N (got M = {M}, N = {N})")
    u, y = np.asarray(u, float), np.asarray(y, float)
    s = Setup(u, y, float(T), N, M, x0, offset, 0.0 if delay == "estimate" else float(delay))
    starts, info = starts_from_data(s)
    if start:
        if any(not 1 <= k <= N for k in start) or not all(np.isfinite(list(start.values()))):
            raise ValueError(f"a denominator start needs finite den_1 … den_{N}")
        A0 = np.array(starts[0][1], float)
        for k, v in start.items():
            A0[k] = float(v)
        starts.insert(0, ("--init", A0))
    best, optima, n_grid = global_search(s, starts)
    A = best.den
    if delay == "estimate":
        A, tau, info["delay_profile"] = _estimate_delay(
            s, A, tau_max if tau_max is not None else min(0.1 * y.size * T, 50 * T))
        s = Setup(u, y, s.T, N, M, x0, offset, tau)
    A, n_polish = polish(s, A)
    beta, r = solve_linear(s.psi(A), y)
    J = output_jacobian(s, A, beta, delay == "estimate")
    names = ([f"den_{i}" for i in range(1, N + 1)] + [f"num_{i}" for i in range(M + 1)]
             + ([f"x0_{j}" for j in range(N)] if x0 == "estimate" else [])
             + (["offset"] if offset else []) + (["delay"] if delay == "estimate" else []))
    values = np.r_[A[1:], beta, [s.delay] if delay == "estimate" else []]
    nu, du = units or (["1"] * (M + 1), ["1"] * N)
    unit_list = (list(du) + list(nu) + ["1"] * (len(names) - N - M - 1 - (delay == "estimate"))
                 + (["s"] if delay == "estimate" else []))
    fit = build_result(names, unit_list, values, r, J, method="output-error transfer function "
                       "(variable projection, Levenberg-Marquardt)",
                       nfev=sum(o.nfev for o in optima) + n_grid + n_polish,
                       starts_tried=len(optima))
    its = {"local_searches": len(optima), "grid_evaluations": n_grid,
           "best_start": best.start,
           "distinct_optima": len(distinct([o for o in optima if o.every == 1]))}
    if best.every == 1 and any(o.every > 1 for o in optima):
        its["start_rows_every"] = max(o.every for o in optima)
    return TFModel(beta[:M + 1], A, s.delay, s, beta, fit, y - r, info, its)


def distinct(optima, rtol: float = 1e-4) -> list[Optimum]:
    """The local optima, one per cost level and pole set."""
    out: list[Optimum] = []
    for o in sorted(optima, key=lambda o: o.cost):
        p = np.sort_complex(np.roots(o.den))
        if not any(abs(c.cost - o.cost) <= rtol * c.cost and
                   np.allclose(np.sort_complex(np.roots(c.den)), p, rtol=1e-3, atol=1e-6)
                   for c in out):
            out.append(o)
    return out


def simulate_on(model: TFModel, u, y) -> tuple[np.ndarray, np.ndarray]:
    """The model on another record: its numerator and denominator fixed, the record's own
    initial state (and offset) estimated as in the fit (MATLAB ``compare`` with estimated
    initial conditions). Returns (ŷ, the linear coefficients used)."""
    s = replace_setup(model.setup, u, y)
    Psi = s.psi(model.den)
    M = model.setup.M
    forced = Psi[:, :M + 1] @ model.num
    rest = Psi[:, M + 1:]
    if rest.shape[1] == 0:
        return forced, model.num
    c = solve_linear(rest, np.asarray(y, float) - forced)[0]
    return forced + rest @ c, np.r_[model.num, c]


def replace_setup(s: Setup, u, y) -> Setup:
    return Setup(np.asarray(u, float), np.asarray(y, float), s.T, s.N, s.M, s.x0, s.offset,
                 s.delay)
