"""Hammerstein–Wiener models by output error, jointly over every record (``heli-id fit hw``).

Model
-----
    w_i = f_i(u_i)                      a static input map per input (:mod:`.maps`)
    z   = Σ_i B_i/A · e^(−sτ) w_i       the linear block (:mod:`.linear`: continuous with
                                        exact ZOH, or discrete), from rest or an estimated state
    ŷ   = g(z) + d                      a static output map, an optional output offset d

The maps' normalisation (each passes its signal with unit slope, the linear block carries the
static gain) is stated in :mod:`.maps`. The cost is the simulation error Σ_records ‖y − ŷ‖²
(MATLAB ``nlhw``'s output error), minimised by the project's Levenberg–Marquardt
(:func:`heli_id.solvers.lm.levenberg_marquardt`) on the exact Jacobian: the maps'
derivatives are exact (:func:`.maps.evaluate`), the linear block's forward sensitivities are
those of its own sampled recursion (:mod:`.linear`), chained through g'(z).

Starts
------
1. The linear model of the same data: ``fit tf`` (its data-driven starts and multi-start,
   :func:`heli_id.kinds.tf.fit_tf`) of the most excited input, with the fit's own initial
   state and delay rule; its denominator (and delay) start the linear block; in discrete time
   its poles mapped by z = e^(pT).
2. A deterministic multi-start over the thresholds and limits: every map's candidates from the
   data's quantiles (:func:`.maps.threshold_starts`), the input maps one after the other (the
   others at their incumbent), the output map's limits at the output's extremes, inner
   quantiles, or beyond the data. For each candidate the numerators (and initial states and
   offset) are linear: least squares on the samples the output map passes (strictly inside a
   saturation's limits), then the cost of the whole model; the :data:`N_LOCAL` best
   candidates are searched by LM, the best optimum kept.

Standard errors: s²·(JᵀJ)⁻¹ on the exact Jacobian (:func:`heli_id.solvers.result.build_result`),
the Newey–West sandwich when the residuals are coloured
(:func:`heli_id.solvers.uncertainty.coloured_residual_errors`, records kept apart). A
threshold the data never cross (a dead zone never entered, a stop never reached) leaves its
Jacobian column zero: the identifiability analysis names it, its variance is infinite.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from heli_id.errors import FitError
from heli_id.solvers.lm import levenberg_marquardt
from heli_id.kinds.hw import maps
from heli_id.kinds.hw.linear import block

N_LOCAL = 3
#: discrete time, --delay estimate: at most this many whole-sample delays fitted
DELAY_WALK = 8


@dataclass(frozen=True)
class Structure:
    """What a fit is of: signals, maps, orders, the linear block's time, nuisance terms."""

    inputs: tuple[str, ...]
    output: str
    in_maps: tuple[maps.MapSpec, ...]
    out_map: maps.MapSpec
    time: str                 # continuous | discrete
    N: int
    M: int
    T: float
    x0: str = "zero"          # zero | estimate
    offset: bool = False
    delay_free: bool = False  # τ estimated (continuous time)

    @property
    def linear(self):
        return block(self.time, self.N, self.M, self.T)

    def names(self, records: int) -> list[str]:
        out = [f"{u}_{n}" for u, m in zip(self.inputs, self.in_maps) for n in m.names]
        out += [f"den_{j}" for j in range(1, self.N + 1)]
        out += [f"num_{u}_{i}" for u in self.inputs for i in range(self.M + 1)]
        out += ["delay"] if self.delay_free else []
        out += [f"{self.output}_{n}" for n in self.out_map.names]
        out += ["offset"] if self.offset else []
        if self.x0 == "estimate":
            out += [f"x0_{r}_{j}" for r in range(records) for j in range(self.N)]
        return out

    def slices(self, records: int) -> dict:
        """Where each block of θ sits."""
        at, out = 0, {}

        def take(key, n):
            nonlocal at
            out[key] = slice(at, at + n)
            at += n
        for i, m in enumerate(self.in_maps):
            take(("in", i), m.size)
        take("den", self.N)
        for i in range(len(self.inputs)):
            take(("num", i), self.M + 1)
        take("delay", 1 if self.delay_free else 0)
        take("out", self.out_map.size)
        take("offset", 1 if self.offset else 0)
        for r in range(records):
            take(("x0", r), self.N if self.x0 == "estimate" else 0)
        out["size"] = at
        return out


@dataclass
class Data:
    """One record's signals: inputs (n × m) and output (n)."""

    U: np.ndarray
    y: np.ndarray
    label: str = ""


def den_of(s: Structure, theta, sl) -> np.ndarray:
    return np.r_[1.0, theta[sl["den"]]]


def delay_of(s: Structure, theta, sl, fixed: float) -> float:
    return max(float(theta[sl["delay"]][0]), 0.0) if s.delay_free else fixed


def simulate(s: Structure, theta, data: Data, r: int, records: int, delay: float = 0.0,
             jac: bool = False):
    """ŷ of record r (and its Jacobian over all of θ, n × p, when ``jac``)."""
    theta = np.asarray(theta, float)
    sl = s.slices(records)
    lin, A = s.linear, den_of(s, theta, sl)
    tau = delay_of(s, theta, sl, delay)
    n = data.y.size
    z = np.zeros(n)
    J = np.zeros((n, sl["size"])) if jac else None
    for i, spec in enumerate(s.in_maps):
        p, b = theta[sl[("in", i)]], theta[sl[("num", i)]]
        if not jac:
            z += lin.forced(A, b, tau, maps.evaluate(spec, data.U[:, i], p, False))
            continue
        w, _, dw = maps.evaluate(spec, data.U[:, i], p)
        zi, da, db, dt = lin.forced_sens(A, b, tau, w)
        z += zi
        J[:, sl[("num", i)]] = db
        J[:, sl[("in", i)]] = lin.filtered(A, b, tau, dw)
        if da is not None:
            J[:, sl["den"]] += da
        if s.delay_free:
            J[:, sl["delay"]] += dt[:, None] if dt.ndim == 1 else dt
    if s.x0 == "estimate":
        x0 = theta[sl[("x0", r)]]
        if jac:
            zf, da, R = lin.free_sens(A, x0, n)
            J[:, sl[("x0", r)]] = R
            if da is not None:
                J[:, sl["den"]] += da
        else:
            zf = lin.free(A, x0, n)
        z = z + zf
    if jac and s.time == "discrete":
        J[:, sl["den"]] = lin.poles_sens(A, z)
    q = theta[sl["out"]]
    d = float(theta[sl["offset"]][0]) if s.offset else 0.0
    if not jac:
        return maps.evaluate(s.out_map, z, q, False) + d
    yhat, gz, dq = maps.evaluate(s.out_map, z, q)
    J *= gz[:, None]
    J[:, sl["out"]] = dq
    if s.offset:
        J[:, sl["offset"]] = 1.0
    return yhat + d, J


# ------------------------------------------------------------------ the joint residual
@dataclass
class Problem:
    s: Structure
    data: list[Data]
    delay: float = 0.0                # the fixed delay [s] (continuous, not estimated; the
    #                                   discrete block's nk = 1 + round(delay/T))

    @property
    def records(self) -> int:
        return len(self.data)

    def residual(self, theta) -> np.ndarray:
        try:
            with np.errstate(all="ignore"):
                r = np.concatenate([d.y - simulate(self.s, theta, d, k, self.records, self.delay)
                                    for k, d in enumerate(self.data)])
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return np.full(sum(d.y.size for d in self.data), np.inf)
        return r if np.all(np.isfinite(r)) else np.full(r.size, np.inf)

    def residual_jacobian(self, theta):
        rs, Js = [], []
        for k, d in enumerate(self.data):
            with np.errstate(all="ignore"):
                yh, J = simulate(self.s, theta, d, k, self.records, self.delay, jac=True)
            rs.append(d.y - yh)
            Js.append(-J)
        return np.concatenate(rs), np.vstack(Js)

    def cost(self, theta) -> float:
        r = self.residual(theta)
        return float(r @ r) if np.all(np.isfinite(r)) else np.inf

    @property
    def max_delay(self) -> float:
        """The delay search's bound [s]: a tenth of the longest record, at most 100 samples."""
        return min(0.1 * max(d.y.size for d in self.data), 100) * self.s.T

    def bounds(self):
        """τ within [0, :attr:`max_delay`]; the thresholds and stops within their signal's
        range widened by its span on either side (beyond, a threshold only shifts a constant
        through the linear block: not a dead zone or a stop of the record any more); a dead
        zone's lower slope ≥ 0 (the map monotone, as a motor's is)."""
        sl = self.s.slices(self.records)
        lo, hi = np.full(sl["size"], -np.inf), np.full(sl["size"], np.inf)
        if self.s.delay_free:
            lo[sl["delay"]] = 0.0
            hi[sl["delay"]] = self.max_delay
        sigs = [(m, sl[("in", i)], np.concatenate([d.U[:, i] for d in self.data]))
                for i, m in enumerate(self.s.in_maps)]
        sigs.append((self.s.out_map, sl["out"], np.concatenate([d.y for d in self.data])))
        for m, cols, x in sigs:
            if m.kind in ("deadzone", "saturation"):
                span = float(np.ptp(x)) or 1.0
                idx = np.arange(cols.start, cols.start + 2)
                lo[idx], hi[idx] = x.min() - span, x.max() + span
            if m.kind == "deadzone":                  # a dead zone's map is monotone
                lo[cols.start + 2] = 0.0
        return lo, hi


@dataclass
class Optimum:
    theta: np.ndarray
    cost: float
    start: str
    iterations: int
    status: str


def local_search(prob: Problem, theta0, label: str, max_iter: int = 200) -> Optimum:
    lo, hi = prob.bounds()
    res = levenberg_marquardt(prob.residual_jacobian, prob.residual, np.asarray(theta0, float),
                              lo, hi, max_iter=max_iter, ftol=1e-10)
    return Optimum(res.x, float(res.residual @ res.residual), label, res.iterations, res.status)


# ------------------------------------------------------------------ starts
def linear_part(prob: Problem, theta, rows) -> np.ndarray:
    """θ with the numerators, initial states and offset by least squares for the rest of θ
    fixed (the output map taken as the identity on ``rows``, the samples it passes)."""
    s, sl = prob.s, prob.s.slices(prob.records)
    lin, A = s.linear, den_of(s, theta, sl)
    tau = delay_of(s, theta, sl, prob.delay)
    cols = [k for key in sl if isinstance(key, tuple) and key[0] in ("num", "x0")
            for k in range(sl[key].start, sl[key].stop)] + \
        (list(range(sl["offset"].start, sl["offset"].stop)))
    X, Y = [], []
    for r, d in enumerate(prob.data):
        n = d.y.size
        G = np.zeros((n, sl["size"]))
        for i, spec in enumerate(s.in_maps):
            w = maps.evaluate(spec, d.U[:, i], theta[sl[("in", i)]], False)
            G[:, sl[("num", i)]] = lin.columns(A, tau, w)
        if s.x0 == "estimate":
            G[:, sl[("x0", r)]] = lin.free_sens(A, np.zeros(s.N), n)[2]
        if s.offset:
            G[:, sl["offset"]] = 1.0
        X.append(G[rows[r]][:, cols])
        Y.append(d.y[rows[r]])
    X, Y = np.vstack(X), np.concatenate(Y)
    out = np.array(theta, float)
    if X.shape[0] > len(cols):
        out[cols] = np.linalg.lstsq(X, Y, rcond=None)[0]
    return out


def passed_rows(prob: Problem, q) -> list[np.ndarray]:
    """The samples the output map passes unchanged (inside a saturation's limits, outside a
    dead zone's band; all of them for the other maps)."""
    m = prob.s.out_map
    out = []
    for d in prob.data:
        if m.kind == "saturation":
            tol = 1e-9 * (np.ptp(d.y) or 1.0)
            out.append((d.y > q[0] + tol) & (d.y < q[1] - tol))
        elif m.kind == "deadzone":
            out.append(np.abs(d.y) > 1e-9 * (np.ptp(d.y) or 1.0))
        else:
            out.append(np.ones(d.y.size, bool))
    return [o if o.sum() > 4 * (prob.s.M + 2) else np.ones(o.size, bool) for o in out]


@dataclass
class Start:
    theta: np.ndarray
    label: str
    cost: float = np.inf


@dataclass
class Search:
    best: Optimum
    optima: list = field(default_factory=list)
    candidates: int = 0


def candidate(prob: Problem, theta, q, label) -> Start:
    sl = prob.s.slices(prob.records)
    th = np.array(theta, float)
    th[sl["out"]] = q
    th = linear_part(prob, th, passed_rows(prob, q))
    return Start(th, label, prob.cost(th))


def multistart(prob: Problem, theta0, init: dict | None = None) -> list[Start]:
    """The candidates of the deterministic multi-start (module doc), the best first: the
    output map's, then the delay's (a grid from 0 to a quarter of the record's slowest
    time constant's worth of samples, when it is estimated), then each input map's; with
    ``init`` (--init), those from the given values beside those from the data's (a start
    off the data's range is then outdone, not followed)."""
    found = _multistart(prob, theta0, init)
    if init:
        found = sorted(found + _multistart(prob, theta0, None), key=lambda c: c.cost)
    return found


def _multistart(prob: Problem, theta0, init: dict | None) -> list[Start]:
    s, sl = prob.s, prob.s.slices(prob.records)
    y_all = np.concatenate([d.y for d in prob.data])
    outs = maps.threshold_starts(s.out_map, y_all)
    theta = np.array(theta0, float)
    for i, spec in enumerate(s.in_maps):
        theta[sl[("in", i)]] = maps.identity_params(spec, np.concatenate(
            [d.U[:, i] for d in prob.data]))
    theta = _apply_init(prob, theta, init)
    tried = [candidate(prob, theta, q, f"{s.output} {np.round(q, 4).tolist()}") for q in outs]
    best = min(tried, key=lambda c: c.cost)
    if s.delay_free:
        for tau in delay_grid(prob):
            th = np.array(best.theta, float)
            th[sl["delay"]] = tau
            tried.append(candidate(prob, _apply_init(prob, th, init), th[sl["out"]],
                                   f"delay {tau:.4g} s"))
        best = min(tried, key=lambda c: c.cost)
    for i, spec in enumerate(s.in_maps):
        u = np.concatenate([d.U[:, i] for d in prob.data])
        starts = maps.threshold_starts(spec, u)
        if spec.kind in ("poly", "pwlinear"):
            starts.append(basis_start(prob, best.theta, i))
        for p in starts:
            th = np.array(best.theta, float)
            th[sl[("in", i)]] = p
            th = _apply_init(prob, th, init)
            for q in outs:
                tried.append(candidate(prob, th, q, f"{s.inputs[i]} {np.round(p, 4).tolist()}, "
                                       f"{s.output} {np.round(q, 4).tolist()}"))
        best = min(tried, key=lambda c: c.cost)
    return sorted([t for t in tried if np.isfinite(t.cost)], key=lambda c: c.cost)


def basis(spec: maps.MapSpec, u) -> np.ndarray:
    """The functions a polynomial or piecewise-linear map is a combination of: u and
    s·(u/s)^j, or the break points' hat functions."""
    if spec.kind == "poly":
        return np.column_stack([np.ones_like(u), u] + [spec.scale * (u / spec.scale) ** j
                                                       for j in range(2, spec.order + 1)])
    b = np.asarray(spec.breaks, float)
    i, w = maps.hats(b, u)
    H = np.zeros((u.size, b.size))
    H[np.arange(u.size), i] = 1 - w
    H[np.arange(u.size), i + 1] += w
    return H


def basis_start(prob: Problem, theta, i: int) -> np.ndarray:
    """A polynomial or piecewise-linear input map's start by the over-parameterised
    Hammerstein regression (Bai 1998): z is linear in the products b_m·c_j of the numerator
    and the map's coefficients, solved by least squares on the samples the output map passes
    (the other blocks at θ), then the best rank-one factor, normalised as :mod:`.maps`
    states."""
    s, sl = prob.s, prob.s.slices(prob.records)
    spec, A = s.in_maps[i], den_of(s, theta, sl)
    tau, m1 = delay_of(s, theta, sl, prob.delay), s.M + 1
    rows = passed_rows(prob, theta[sl["out"]])
    X, Y = [], []
    for r, d in enumerate(prob.data):
        B = basis(spec, d.U[:, i])
        cols = [s.linear.columns(A, tau, B[:, j]) for j in range(B.shape[1])]
        cols += [s.linear.columns(A, tau, maps.evaluate(sp, d.U[:, k], theta[sl[("in", k)]],
                                                        False))
                 for k, sp in enumerate(s.in_maps) if k != i]
        if s.x0 == "estimate":
            cols.append(np.column_stack([s.linear.free_sens(A, np.zeros(s.N), d.y.size)[2]]
                                        + [np.zeros((d.y.size, s.N))] * r))
        cols.append(np.ones((d.y.size, 1)))
        X.append(np.column_stack(cols)[rows[r]])
        Y.append(d.y[rows[r]])
    width = max(x.shape[1] for x in X)
    X = np.vstack([np.pad(x, ((0, 0), (0, width - x.shape[1]))) for x in X])
    beta = np.linalg.lstsq(X, np.concatenate(Y), rcond=None)[0]
    k = spec.order + (spec.kind == "poly")
    U, sv, Vt = np.linalg.svd(beta[:k * m1].reshape(k, m1))
    c = U[:, 0] * sv[0]
    if spec.kind == "poly":     # f(s) − f(0) = s·Σ_(j≥1) c_j: normalised to s
        g = c[1:].sum()
        return np.r_[c[0], c[2:]] / g if g else np.zeros(spec.order)
    b = np.asarray(spec.breaks, float)
    k = (c[-1] - c[0]) / (b[-1] - b[0])
    return (c / k)[:-1] if k else maps.identity_params(spec, b)


def delay_grid(prob: Problem) -> np.ndarray:
    """τ candidates [s]: 0, then log-spaced sample multiples up to the search's bound."""
    k = np.unique(np.round(np.geomspace(1, max(prob.max_delay / prob.s.T, 2.0), 12)))
    return np.r_[0.0, k * prob.s.T]


def _apply_init(prob: Problem, theta, init) -> np.ndarray:
    if not init:
        return theta
    names = prob.s.names(prob.records)
    th = np.array(theta, float)
    for k, v in init.items():
        if k in names:
            th[names.index(k)] = float(v)
    return th


def distinct_starts(starts: list[Start], count: int) -> list[Start]:
    out: list[Start] = []
    for c in starts:
        if not any(abs(c.cost - o.cost) <= 1e-9 * max(o.cost, 1e-300) for o in out):
            out.append(c)
        if len(out) >= count:
            break
    return out


def global_search(prob: Problem, theta0, init: dict | None = None) -> Search:
    starts = multistart(prob, theta0, init)
    if not starts:
        raise FitError("hw: no starting point gives a finite simulation; check the signals")
    optima = [local_search(prob, c.theta, c.label) for c in distinct_starts(starts, N_LOCAL)]
    optima = [o for o in optima if np.isfinite(o.cost)]
    if not optima:
        raise FitError("hw: no local search converged; try other orders or nonlinearities")
    return Search(min(optima, key=lambda o: o.cost), optima, len(starts))


# ------------------------------------------------------------------ the linear start
def linear_start(s: Structure, data: list[Data], delay) -> tuple[np.ndarray, float, dict]:
    """(den, delay [s], info) of ``fit tf`` on the longest record's most excited input (the
    fit's own x0 rule and fixed delay; an estimated delay is started by the multi-start's
    delay grid); in discrete time its poles mapped by z = e^(pT)."""
    from heli_id.kinds.tf import fit_tf

    d = max(data, key=lambda d: d.y.size)
    i = int(np.argmax([np.ptp(d.U[:, k]) for k in range(d.U.shape[1])]))
    try:
        m = fit_tf(d.U[:, i], d.y, s.T, s.N, min(s.M, s.N - 1), x0=s.x0, offset=s.offset,
                   delay=0.0 if delay == "estimate" else float(delay or 0.0))
    except (ValueError, FitError, np.linalg.LinAlgError) as e:
        raise FitError(f"hw: the linear start (fit tf of {s.inputs[i]}) failed: {e}") from None
    den, tau = np.asarray(m.den, float), float(m.delay)
    if s.time == "discrete":
        den = np.real(np.poly(np.exp(np.roots(den) * s.T)))
    info = {"linear_start": {"input": s.inputs[i], "record": d.label, "den": den.tolist(),
                             "delay_s": tau, "fit_percent": _fit_percent(d.y, m.yhat)}}
    return den, tau, info


def _fit_percent(y, yhat) -> float:
    from heli_id.solvers.residuals import fit_percent

    return float(fit_percent(y, yhat))


@dataclass
class HWFit:
    """A fitted Hammerstein–Wiener model: the structure, θ, the fixed delay, the FitResult
    (over θ), each record's simulation, and how the search went."""

    s: Structure
    theta: np.ndarray
    delay: float
    fit: object
    yhat: list
    search: dict


def fit_hw(s: Structure, data: list[Data], *, delay: float | str = 0.0,
           init: dict | None = None, units: list[str] | None = None, start=None) -> HWFit:
    """The output-error fit of the module docstring; ``delay``: seconds (fixed) or
    ``"estimate"``; ``units``: the units of θ's entries (for the FitResult); ``start``: the
    linear start (den, delay, info) when the caller has it."""
    from heli_id.solvers.result import build_result

    den, tau, info = start or linear_start(s, data, delay)
    if delay == "estimate" and s.time == "discrete":
        return _discrete_delay_profile(s, data, (den, tau, info), init, units)
    prob = Problem(s, data, 0.0 if s.delay_free else float(delay))
    sl = s.slices(len(data))
    theta0 = np.zeros(sl["size"])
    theta0[sl["den"]] = den[1:]
    if s.delay_free:
        theta0[sl["delay"]] = tau
    search = global_search(prob, theta0, init)
    best = search.best
    r, J = prob.residual_jacobian(best.theta)
    names = s.names(len(data))
    lo, hi = prob.bounds()
    at = [n for n, v, a, b in zip(names, best.theta, lo, hi)
          if np.isfinite(a) and v <= a + 1e-9 * max(1.0, abs(a))
          or np.isfinite(b) and v >= b - 1e-9 * max(1.0, abs(b))]
    fit = build_result(names, units or ["1"] * len(names), best.theta, r, J,
                       method="Hammerstein-Wiener output error (exact sensitivities, "
                       "Levenberg-Marquardt)", success=best.status != "stalled", at_bound=at,
                       nfev=sum(o.iterations for o in search.optima),
                       starts_tried=search.candidates)
    parts = np.split(r, np.cumsum([d.y.size for d in data])[:-1])
    yhat = [d.y - r_k for d, r_k in zip(data, parts)]
    info.update({"candidates": search.candidates, "local_searches": len(search.optima),
                 "best_start": best.start, "lm_status": best.status,
                 "local_costs": [float(o.cost) for o in search.optima]})
    return HWFit(s, best.theta, prob.delay, fit, yhat, info)


def _discrete_delay_profile(s, data, start, init, units) -> HWFit:
    """Discrete time with the delay estimated: from the whole-sample delay of the lowest cost
    on the multi-start's delay grid (:func:`_discrete_delay_guess`), a walk to the
    neighbouring delay while the fitted cost falls (a fit at each, at most
    :data:`DELAY_WALK` of them); the profile in the search's diagnostics."""
    fits: dict[int, HWFit] = {}

    def at(k):
        if k not in fits:
            fits[k] = fit_hw(s, data, delay=k * s.T, init=init, units=units,
                             start=(start[0], k * s.T, dict(start[2])))
        return fits[k].fit.ssr
    k = _discrete_delay_guess(s, data, start[0])
    while len(fits) < DELAY_WALK:
        here, nxt = at(k), min((kk for kk in (k - 1, k + 1) if kk >= 0), key=at)
        if at(nxt) >= here:
            break
        k = nxt
    best = fits[min(fits, key=lambda kk: fits[kk].fit.ssr)]
    best.search["delay_profile"] = [(kk * s.T, float(f.fit.ssr)) for kk, f in sorted(fits.items())]
    return best


def _discrete_delay_guess(s: Structure, data: list[Data], den) -> int:
    """The delay [samples] of :func:`delay_grid` whose first multi-start stage (the input maps
    at the identity, the output map's candidates, the numerators by least squares) costs
    least."""
    sl = s.slices(len(data))
    theta = np.zeros(sl["size"])
    theta[sl["den"]] = den[1:]
    for i, spec in enumerate(s.in_maps):
        theta[sl[("in", i)]] = maps.identity_params(spec, np.concatenate([d.U[:, i]
                                                                          for d in data]))
    outs = maps.threshold_starts(s.out_map, np.concatenate([d.y for d in data]))
    costs = []
    for tau in delay_grid(Problem(s, data, 0.0)):
        prob = Problem(s, data, float(tau))
        costs.append((min(candidate(prob, theta, q, "").cost for q in outs), tau))
    return int(round(min(costs)[1] / s.T))
