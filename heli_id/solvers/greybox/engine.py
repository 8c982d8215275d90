"""Grey-box fitting of a CasADi model to logged records (the dynamic experiments).

The model is one CasADi function ẋ = f(x, u, p) with outputs y = h(x, u, p) (from
:mod:`heli_id.models`). Each record is integrated with a fixed-step RK4 matched to its sample
time, the measured input held over each sample and entering the integrator as a parameter.
Unknowns are the fitted model parameters (shared by all records, or local: one value per
record), and each record's free initial states.

Cost: ½·Σ_records Σ_k ‖w ⊙ (h(x_k, u_k, p) − y_k)‖².

- ``shooting="single"``: x_k comes from simulating the record from its initial state; the
  residuals' Jacobian comes from forward sensitivities propagated with the state through the
  same RK4 step (one pass, no AD through the long graph, :mod:`heli_id.solvers.greybox.sensitivity`);
  Levenberg–Marquardt with bounds (:mod:`heli_id.solvers.lm`) keeps physical parameters
  positive, one Jacobian per accepted step and a plain simulation per trial.
- ``shooting="multiple"``: each record is cut into intervals, every interval started from its
  own state, continuity a constraint; nodes from the data, a frozen-node start and a
  generalised Gauss–Newton (:mod:`heli_id.solvers.greybox.shooting`), then single shooting polishes.
  Long, lightly damped or unstable records are then no longer a wildly nonlinear function of
  the parameters far from the optimum (Bock & Plitt 1984; Ljung, System Identification §12).
- ``shooting="auto"``: single, unless the start shows it would be lost (a non-finite or
  meaningless simulation, parameters without effect, a model growing by 1e6 over the record)
  or it ends poorly.

Variables are scaled by their starting values. The covariance comes from the final Jacobian of
the single-shooting residuals at the solution: s²·(JᵀJ)⁻¹ for one output; for several, the
sandwich with one residual variance per output (``per_output_covariance`` of
:mod:`heli_id.solvers.uncertainty`), since no output weighting makes every output's weighted noise
alike in advance (spread weights give a quiet output a large weight, whatever its noise).
The result is the same :class:`FitResult` as every other fit, with the residual tests
attached.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, NamedTuple

import numpy as np

from heli_id.errors import FitError
from heli_id.solvers.nonlinear import deterministic_starts
from heli_id.solvers.compiled import record_loop
from heli_id.solvers.greybox.sensitivity import rk4_step, sens_functions
from heli_id.solvers.result import FitResult, build_result, solve_scaled
from heli_id.solvers.uncertainty import per_output_covariance
from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord


@dataclass(kw_only=True)
class GreyBoxFit:
    result: FitResult
    predictions: list[np.ndarray]        # per record, N×ny simulated outputs
    states: list[np.ndarray]             # per record, N×nx
    values: dict[str, Any]               # fitted parameters (local ones as lists)
    x0: list[np.ndarray]
    shooting: str
    iterations: int
    solver_status: str
    param_index: dict[str, list[int]]    # name -> indices into result.values
    upstream_cov: np.ndarray | None = None   # covariance added by the upstream parameters
    own: FitResult | None = None         # the result before that was added (the fit's alone)
    # residuals r(w) of the decision vector (for the report's cost slices)
    residual: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    n_params: int = 0                    # model parameters among result.names (then x0s)
    lift_reasons: list[str] = field(default_factory=list)   # why multiple shooting was used
    lift_info: dict[str, Any] = field(default_factory=dict)  # its intervals and stages
    optima: list = field(default_factory=list)   # the global search's distinct optima

    def slices(self):
        """The cost along each fitted model parameter, the others held at the estimate."""
        from heli_id.solvers.profiles import slices

        r = self.result
        return slices(self.residual, r.values, r.stderr, r.names, range(self.n_params), r.ssr,
                      r.s2)


class _Layout:
    """Decision vector: [fitted globals, locals per record, free x0 per record] (scaled)."""

    def __init__(self, prob: GreyBoxProblem):
        self.prob = prob
        self.glob = [n for n in prob.fit if n not in prob.local]
        self.loc = [n for n in prob.fit if n in prob.local]
        R = len(prob.records)
        names, units, x0v, lo, hi = [], [], [], [], []
        for n in self.glob:
            names.append(n); units.append(prob.units.get(n, ""))
            x0v.append(prob.values[n]); lo.append(prob.lower.get(n, -np.inf)); hi.append(prob.upper.get(n, np.inf))
        for r in range(R):
            for n in self.loc:
                names.append(f"{n}[{r}]" if R > 1 else n); units.append(prob.units.get(n, ""))
                v = prob.values[n]
                x0v.append(v[r] if np.ndim(v) else v)
                lo.append(prob.lower.get(n, -np.inf)); hi.append(prob.upper.get(n, np.inf))
        self.n_par = len(names)
        sn = list(prob.state_names) or [f"x{i}" for i in range(len(prob.records[0].x0))]
        su = list(prob.state_units) or [""] * len(sn)
        nx = len(sn)
        xlo = np.full(nx, -np.inf) if prob.x0_lower is None else np.asarray(prob.x0_lower, float)
        xhi = np.full(nx, np.inf) if prob.x0_upper is None else np.asarray(prob.x0_upper, float)
        for r, rec in enumerate(prob.records):
            for i, free in enumerate(rec.x0_free):
                if free:
                    names.append(f"x0.{sn[i]}" + (f"[{r}]" if R > 1 else ""))
                    units.append(su[i]); x0v.append(float(np.clip(rec.x0[i], xlo[i], xhi[i])))
                    lo.append(xlo[i]); hi.append(xhi[i])
        self.names, self.units = names, units
        self.start = np.array(x0v, float)
        self.lo, self.hi = np.array(lo, float), np.array(hi, float)
        scale = np.abs(self.start)
        self.scale = np.where(scale > 0, scale, 1.0)

    def pieces(self, w):
        """Symbolic or numeric split: per record (p vector, x0 vector)."""
        import casadi as ca

        prob = self.prob
        g = {n: w[i] for i, n in enumerate(self.glob)}
        k = len(self.glob)
        out = []
        xi = self.n_par
        for r, rec in enumerate(prob.records):
            vals = dict(g)
            for j, n in enumerate(self.loc):
                vals[n] = w[k + r * len(self.loc) + j]
            p = ca.vertcat(*[vals[n] if n in vals else float(np.ravel(prob.values[n])[r]
                                                             if np.ndim(prob.values[n]) else prob.values[n])
                             for n in prob.param_names])
            xs = []
            for i, free in enumerate(rec.x0_free):
                if free:
                    xs.append(w[xi]); xi += 1
                else:
                    xs.append(float(rec.x0[i]))
            out.append((p, ca.vertcat(*xs)))
        return out


class _SensEval:
    """Residuals and their exact Jacobian w.r.t. the (unscaled) decision vector, by forward
    sensitivities, record by record."""

    def __init__(self, prob: GreyBoxProblem, lay: "_Layout"):
        self.prob, self.lay = prob, lay
        self.nx = len(prob.records[0].x0)
        self.nu = prob.records[0].u.shape[1]
        self.npar = len(prob.param_names)
        self.ny = prob.records[0].y.shape[1]
        names = list(prob.param_names)
        self.fit_names = lay.glob + lay.loc
        self.fit_idx = [names.index(n) for n in self.fit_names]
        self.funcs = {}
        self.cache = (None, None, None)
        self.rcache = (None, None)
        # column maps per record: the w index of each sensitivity column
        self.cols = []
        xi = lay.n_par
        for r, rec in enumerate(prob.records):
            cmap = []
            for i, free in enumerate(rec.x0_free):
                if free:
                    cmap.append(xi); xi += 1
            for j, n in enumerate(lay.glob):
                cmap.append(j)
            for j, n in enumerate(lay.loc):
                cmap.append(len(lay.glob) + r * len(lay.loc) + j)
            self.cols.append(np.array(cmap))

    def _f(self, dt, N, n_x0):
        key = (round(dt, 12), N, n_x0)
        if key not in self.funcs:
            step, out, nc = sens_functions(self.prob.f, self.prob.h, self.nx, self.nu,
                                           self.npar, self.ny, self.fit_idx, dt,
                                           self.prob.substeps, n_x0)
            fn = record_loop(step, out, self.nx * (1 + nc), self.nu, self.npar, N, sens=True)
            self.funcs[key] = (fn, nc)
        return self.funcs[key]

    def residual(self, w: np.ndarray) -> np.ndarray:
        """The residuals alone (a simulation without sensitivities: the solvers' trials)."""
        w = np.asarray(w, float).ravel()
        if self.cache[0] is not None and np.array_equal(self.cache[0], w):
            return self.cache[1]
        if self.rcache[0] is not None and np.array_equal(self.rcache[0], w):
            return self.rcache[1]
        import casadi as ca

        prob = self.prob
        W = prob.weights()
        rs = []
        for rec, (p, x0) in zip(prob.records, self.lay.pieces(ca.DM(w))):
            p = np.array(ca.evalf(p)).ravel()
            x0 = np.array(ca.evalf(x0)).ravel()
            Y = self._sim(rec.dt, rec.t.size)(x0, rec.u.T, p)[0]
            rs.append(((Y - rec.y.T) * W[:, None]).ravel(order="F"))
        self.rcache = (w.copy(), np.concatenate(rs))
        return self.rcache[1]

    def _sim(self, dt, N):
        key = ("sim", round(dt, 12), N)
        if key not in self.funcs:
            F = rk4_step(self.prob.f, self.nx, self.nu, self.npar, dt, self.prob.substeps)
            self.funcs[key] = record_loop(F, self.prob.h, self.nx, self.nu, self.npar, N,
                                          sens=False)
        return self.funcs[key]

    def __call__(self, w: np.ndarray):
        w = np.asarray(w, float).ravel()
        if self.cache[0] is not None and np.array_equal(self.cache[0], w):
            return self.cache[1], self.cache[2]
        import casadi as ca

        prob, lay = self.prob, self.lay
        total = sum(rec.t.size for rec in prob.records) * self.ny
        rv, Jv = np.empty(total), np.zeros((total, len(lay.names)))   # filled piece by piece
        at = 0
        pieces = lay.pieces(ca.DM(w))
        for r, (rec, (p, x0)) in enumerate(zip(prob.records, pieces)):
            p = np.array(ca.evalf(p)).ravel()
            x0 = np.array(ca.evalf(x0)).ravel()
            N = rec.t.size
            free = np.flatnonzero(rec.x0_free)
            fn, nc = self._f(rec.dt, N, free.size)
            S0 = np.zeros((self.nx, nc))
            S0[free, np.arange(free.size)] = 1.0
            xa0 = np.concatenate([x0, S0.ravel(order="F")])
            Y, dY = fn(xa0, rec.u.T, p)
            W = prob.weights()
            rows = slice(at, at + N * self.ny)
            at += N * self.ny
            rv[rows] = ((Y - rec.y.T) * W[:, None]).ravel(order="F")
            # dY[:, k] is vec (column-major) of the ny×nc output sensitivity at sample k
            D = dY.reshape(nc, self.ny, N, order="C")       # [c, i, k]
            D = np.transpose(D, (2, 1, 0)) * W[None, :, None]  # [k, i, c]
            Dm = D.reshape(N * self.ny, nc)
            for c, wi in enumerate(self.cols[r]):
                Jv[rows, wi] += Dm[:, c]
        self.cache = (w.copy(), rv, Jv)
        return rv, Jv


def _check_records(prob: GreyBoxProblem) -> None:
    if not prob.records:
        raise FitError("grey-box fit: no records")
    for rec in prob.records:
        if rec.t.size < 3:
            raise FitError(f"{rec.label}: too few samples for a dynamic fit")
        d = np.diff(rec.t)
        if np.max(np.abs(d - d.mean())) > 1e-6 * d.mean() + 1e-9:
            raise FitError(f"{rec.label}: the record is not uniformly sampled (a dynamic fit "
                           "integrates at the sample time)")


class Dimensions(NamedTuple):
    """Sizes of a grey-box problem: states, inputs, outputs, model parameters (all of p)."""

    nx: int
    nu: int
    ny: int
    npar: int


class Engine:
    """One problem's solvers (single and multiple shooting) and the finishing of a solution
    into a :class:`GreyBoxFit`.

    The public part, what :mod:`heli_id.solvers.greybox.shooting` builds its lifted problem from:
    ``problem``, ``dims``, ``fit_index`` (indices into p of the fitted parameters), the
    decision vector's ``names``, ``start``, ``scale``, ``lower`` and ``upper`` (unscaled),
    :meth:`scaled_bounds`, :meth:`numeric_pieces`, :meth:`step_function`,
    :meth:`sensitivity_columns`,
    :meth:`residual`, :meth:`residual_jacobian`. The decision vector w is unscaled; the
    solvers work on z = w / scale."""

    def __init__(self, prob: GreyBoxProblem, max_iter: int):
        self.problem, self.max_iter = prob, max_iter
        self.lift_info: dict[str, Any] = {}
        self._lay = _Layout(prob)
        nx, nu = len(prob.records[0].x0), prob.records[0].u.shape[1]
        npar = len(prob.param_names)
        self.dims = Dimensions(nx, nu, prob.records[0].y.shape[1], npar)
        self._steps = {rec.dt: rk4_step(prob.f, nx, nu, npar, rec.dt, prob.substeps)
                       for rec in prob.records}
        self._ev = _SensEval(prob, self._lay)
        self.fit_index = list(self._ev.fit_idx)
        self.names, self.scale = list(self._lay.names), self._lay.scale
        self.lower, self.upper = self._lay.lo, self._lay.hi
        self.start = self._lay.start
        self.n_params = self._lay.n_par       # model parameters lead the decision vector

    @property
    def prob(self) -> GreyBoxProblem:
        return self.problem

    def scaled_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounds on z = w / scale (infinite where there is none)."""
        lay = self._lay
        return (np.where(np.isfinite(lay.lo), lay.lo / lay.scale, -np.inf),
                np.where(np.isfinite(lay.hi), lay.hi / lay.scale, np.inf))

    def step_function(self, dt: float):
        """The RK4 step F(x, u, p) of records sampled at ``dt`` (CasADi Function)."""
        return self._steps[dt]

    def sensitivity_columns(self, r: int) -> np.ndarray:
        """For record r, the w index of each sensitivity column: first its free initial
        states, then the fitted parameters in the order of ``fit_index``."""
        return self._ev.cols[r]

    def residual(self, w: np.ndarray) -> np.ndarray:
        """Weighted single-shooting residuals at w (a simulation without sensitivities)."""
        return self._ev.residual(w)

    def residual_jacobian(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weighted single-shooting residuals at w and their exact Jacobian dr/dw."""
        return self._ev(w)

    def numeric_pieces(self, w) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per record, (the p vector, the initial state) at w."""
        import casadi as ca

        return [(np.array(ca.evalf(p)).ravel(), np.array(ca.evalf(x)).ravel())
                for p, x in self._lay.pieces(ca.DM(w))]

    def not_finite(self, z: np.ndarray, data: bool = False):
        """Where the model stops being finite along the simulation at z (and with ``data``
        along the states the data give): a :class:`finite.NotFinite`, or None."""
        from heli_id.solvers.greybox.finite import Names, find_not_finite
        from heli_id.solvers.greybox.shooting import data_states

        prob, w = self.prob, z * self._lay.scale
        nx, ny = self.dims.nx, self.dims.ny
        names = Names(list(prob.state_names) or [f"x{i}" for i in range(nx)],
                      list(prob.output_names) or [f"y{i}" for i in range(ny)],
                      list(prob.param_names))
        with np.errstate(all="ignore"):
            states = self.simulate(w)[1]
            pieces = self.numeric_pieces(w)
            Xd = [data_states(prob.f, prob.h, rec, p, 51) for rec, (p, _) in
                  zip(prob.records, pieces)] if data else None
            return find_not_finite(prob.f, prob.h, prob.records, pieces, names, states, Xd)

    def check_start(self, z0: np.ndarray) -> None:
        """Refuse a model whose value or sensitivity is not finite along the simulation
        from the start (:class:`finite.ModelNotFinite`); overflow alone is left to the
        lift to multiple shooting."""
        from heli_id.solvers.greybox.finite import ModelNotFinite

        with np.errstate(all="ignore"):
            r, J = self._ev(z0 * self._lay.scale)
        if np.all(np.isfinite(r)) and np.all(np.isfinite(J)):
            return
        where = self.not_finite(z0)
        if where is not None:
            raise ModelNotFinite(where)

    def solve(self, z0: np.ndarray, shooting: str) -> GreyBoxFit:
        """:meth:`solve_from`; a solver's failure on a non-finite model is said where the
        model stops being finite (:class:`finite.ModelNotFinite`)."""
        from heli_id.solvers.greybox.finite import ModelNotFinite

        try:
            return self.solve_from(z0, shooting)
        except (RuntimeError, np.linalg.LinAlgError) as e:
            where = self.not_finite(z0, data=True)
            if where is not None:
                raise ModelNotFinite(where) from None
            raise FitError(f"grey-box fit: {shooting} shooting failed ({e}): try another "
                           "start (--init NAME=VALUE) or --shooting single") from None

    def solve_from(self, z0: np.ndarray, shooting: str) -> GreyBoxFit:
        """Single shooting from z0; or the lifted problem (:mod:`heli_id.solvers.greybox.shooting`)
        polished by single shooting (whose Jacobian gives the covariance)."""
        from heli_id.solvers.greybox.shooting import lifted_solve

        iters = 0
        if shooting == "multiple":
            zm, _, iters, self.lift_info = lifted_solve(self, z0, min(self.max_iter, 100))
            if np.all(np.isfinite(zm)) and \
                    np.all(np.isfinite(self._ev.residual(zm * self._lay.scale))):
                z0 = zm
        zs, status, it = self.single(z0)
        return self.finish(zs, status, iters + it, shooting)

    def single(self, z0: np.ndarray, max_iter: int | None = None,
               rows: np.ndarray | None = None):
        """Single shooting by Levenberg–Marquardt on the exact sensitivities (scaled z), at
        most ``max_iter`` iterations (the engine's own limit when None); ``rows``: only these
        residuals (the whole record simulated, a subset fitted: a cheap first refinement)."""
        from heli_id.solvers.lm import levenberg_marquardt

        lay, sc = self._lay, self._lay.scale
        take = slice(None) if rows is None else rows

        def rj(z):
            r, J = self._ev(z * sc)
            return r[take], J[take] * sc

        lo = np.where(np.isfinite(lay.lo), lay.lo / sc, -np.inf)
        hi = np.where(np.isfinite(lay.hi), lay.hi / sc, np.inf)
        with np.errstate(all="ignore"):
            try:
                out = levenberg_marquardt(rj, lambda z: self._ev.residual(z * sc)[take], z0,
                                          lo, hi, max_iter=max_iter or self.max_iter)
            except (RuntimeError, np.linalg.LinAlgError):
                return z0, "failed", 0
        return out.x, out.status, out.iterations

    def lift_reasons(self, z0: np.ndarray) -> list[str]:
        """Why single shooting from z0 would be lost (:func:`shooting.lift_reasons`)."""
        from heli_id.solvers.greybox.shooting import data_states, eigen_scales, lift_reasons

        w0 = z0 * self._lay.scale
        with np.errstate(all="ignore"):
            try:
                r0, J0 = self._ev(w0)
            except (RuntimeError, np.linalg.LinAlgError):
                return ["the simulation from the start fails"]
        growth = 0.0
        for rec, (p, _) in zip(self.prob.records, self.numeric_pieces(w0)):
            Xd = data_states(self.prob.f, self.prob.h, rec, p, 51)
            growth = max(growth, eigen_scales(self.prob.f, rec, Xd, p)[1] * (rec.t[-1] - rec.t[0]))
        return lift_reasons(self.prob, r0, J0, growth)

    def _at_bounds(self, wv) -> list[str]:
        lay = self._lay
        # to 1e-6 of the variable's scale: relative to the value alone, a bound 0 had none
        return [n for n, v, a, b, s in zip(lay.names, wv, lay.lo, lay.hi, lay.scale)
                if (np.isfinite(a) and v - a < 1e-6 * max(abs(v), s)) or
                (np.isfinite(b) and b - v < 1e-6 * max(abs(v), s))]

    def simulate(self, wv):
        """Simulated outputs, states and initial states of every record at w."""
        import casadi as ca

        preds, states, x0s = [], [], []
        for rec, (p, x0) in zip(self.prob.records, self._lay.pieces(ca.DM(wv))):
            p = np.array(ca.evalf(p)).ravel()
            x0 = np.array(ca.evalf(x0)).ravel()
            N = rec.t.size
            X = np.array(self._steps[rec.dt].mapaccum(N - 1)(x0, rec.u[:-1].T,
                                                             np.tile(p, (N - 1, 1)).T))
            Xall = np.column_stack([x0, X]).T
            Y = np.array(self.prob.h.map(N)(Xall.T, rec.u.T, np.tile(p, (N, 1)).T)).T
            preds.append(Y); states.append(Xall); x0s.append(x0)
        return preds, states, x0s

    def finish(self, zs, status: str, iters: int, shooting: str) -> GreyBoxFit:
        lay, prob = self._lay, self.prob
        wv = zs * lay.scale
        with np.errstate(all="ignore"):
            r, J = self._ev(wv)          # J = d r / d w
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            r, J = np.full_like(r, np.inf), np.zeros_like(J)
            status = "diverged"
        res = build_result(lay.names, lay.units, wv, -r, -J,
                           method=f"Levenberg-Marquardt on CasADi sensitivities, {shooting} "
                                  "shooting",
                           success=status == "converged",
                           message=status, nfev=iters, at_bound=self._at_bounds(wv))
        ny = prob.records[0].y.shape[1]
        if ny > 1 and status != "diverged":      # one residual variance per output
            res = res.with_covariance(per_output_covariance(res.jacobian, res.residuals, ny))
        preds, states, x0s = self.simulate(wv)
        idx: dict[str, list[int]] = {}
        for i, n in enumerate(lay.names[:lay.n_par]):
            idx.setdefault(n.split("[")[0], []).append(i)
        vals: dict[str, Any] = {
            base: (wv[ii[0]] if len(ii) == 1 and base in lay.glob or len(prob.records) == 1
                   else [float(wv[i]) for i in ii]) for base, ii in idx.items()}
        return GreyBoxFit(result=res, predictions=preds, states=states, values=vals, x0=x0s,
                          shooting=shooting, iterations=iters, solver_status=status,
                          param_index=idx,
                          residual=self._ev.residual, n_params=lay.n_par)

    def restarts(self, best: GreyBoxFit, z0, shooting: str, n: int, poor) -> GreyBoxFit:
        """Deterministic starts of the model parameters around z0; the best acceptable."""
        lay = self._lay
        k = lay.n_par
        lo = np.where(np.isfinite(lay.lo), lay.lo / lay.scale, -np.inf)[:k]
        hi = np.where(np.isfinite(lay.hi), lay.hi / lay.scale, np.inf)[:k]
        cands = [best]
        for s in deterministic_starts(z0[:k], n, lower=lo, upper=hi, spread=3.0):
            zz = z0.copy()
            zz[:k] = s
            try:
                cands.append(self.solve(zz, shooting))
            except (RuntimeError, FitError):
                continue
        good = [c for c in cands if not poor(c)]
        best = min(good or cands, key=lambda c: c.result.ssr)
        return replace(best, result=replace(best.result, starts_tried=len(cands)))


def _with_upstream(g: GreyBoxFit, prob: GreyBoxProblem) -> GreyBoxFit:
    """Linearised propagation of the fixed parameters' uncertainty: at the solution,
    Δθ = −(JθᵀJθ)⁻¹·Jθᵀ·J_up·Δup, so Cov += G·Σ_up·Gᵀ (a new fit; ``g`` is unchanged)."""
    ups = {k: v for k, v in prob.upstream_se.items()
           if v and np.isfinite(v) and k in prob.param_names and k not in prob.fit}
    if not ups:
        return g
    names = list(ups)
    vals = dict(prob.values)
    for base in g.param_index:
        vals[base] = g.values[base]
    recs = [GreyBoxRecord(r.t, r.u, r.y, x0, [False] * len(x0), r.label)
            for r, x0 in zip(prob.records, g.x0)]
    aug = GreyBoxProblem(prob.f, prob.h, prob.param_names, vals, names, prob.units, recs,
                         state_names=prob.state_names, output_weights=prob.output_weights,
                         substeps=prob.substeps)
    la = _Layout(aug)
    Ju = _SensEval(aug, la)(la.start)[1]
    Jt = g.result.jacobian          # d(−r)/dθ from build_result (sign irrelevant here)
    G = solve_scaled(Jt, Ju)        # (JθᵀJθ)⁻¹JθᵀJ_up on the column-scaled Jθ, by SVD
    extra = G @ np.diag([ups[n] ** 2 for n in names]) @ G.T
    return replace(g, result=g.result.with_covariance(g.result.covariance + extra),
                   upstream_cov=extra, own=g.result)


def _default_poor(g: GreyBoxFit, prob: GreyBoxProblem) -> bool:
    """Not converged, not finite, or an output simulated no better than its mean."""
    if not g.result.success or not np.isfinite(g.result.ssr):
        return True
    from heli_id.solvers.greybox.shooting import output_fits

    return bool(np.any(output_fits(prob, g.result.residuals) <= 0))


def fit_greybox(prob: GreyBoxProblem, *, shooting: str = "auto", max_iter: int = 200,
                restarts: int = 6, poor: Callable[[GreyBoxFit], bool] | None = None,
                starts: int = 0) -> GreyBoxFit:
    """Fit ``prob``; see the module docstring. ``shooting="auto"`` lifts to multiple shooting
    when the start says single shooting would be lost (:func:`shooting.lift_reasons`), and
    when single shooting ends poorly (not converged, or an output fitting no better than its
    mean); ``restarts`` deterministic starts are tried when the fit is still poor.
    ``starts`` > 0: the global search of :mod:`heli_id.solvers.greybox.search` instead of
    those restarts (the best kept, the distinct optima in ``GreyBoxFit.optima``)."""
    _check_records(prob)
    poor = poor or (lambda g: _default_poor(g, prob))
    eng = Engine(prob, max_iter)
    z0 = eng.start / eng.scale
    eng.check_start(z0)
    mode, reasons = shooting, []
    if shooting == "auto":
        reasons = eng.lift_reasons(z0)
        mode = "multiple" if reasons else "single"
    try:
        best = eng.solve(z0, mode)
    except FitError as e:
        from heli_id.solvers.greybox.finite import ModelNotFinite

        if isinstance(e, ModelNotFinite) or shooting != "auto" or mode == "single":
            raise
        mode, reasons = "single", []      # the lifted problem failed: single shooting alone
        best = eng.solve(z0, mode)
    if shooting == "auto" and mode == "single" and poor(best):
        mode = "multiple"
        reasons = ["single shooting from the start ended poorly"]
        try:
            ms = eng.solve(z0, mode)
        except FitError:        # the single-shooting result stands, said as poor
            ms = None
        if ms is not None and (not poor(ms) or ms.result.ssr < best.result.ssr):
            best = ms
    if poor(best) and restarts > 0 and mode == "single" and starts <= 0:
        # other starts are cheap in single shooting; a lifted fit that ends poorly is
        # reported as it is (the data or the model say so, not the start)
        best = eng.restarts(best, z0, mode, restarts, poor)
    optima = []
    if starts > 0:
        from heli_id.solvers.greybox.search import global_search

        info = dict(eng.lift_info)
        best, optima = global_search(eng, best, z0, starts, poor)
        eng.lift_info = info
        if best.shooting == "single" and mode == "multiple":
            reasons = []          # a design start's single-shooting fit won
    best = replace(best, lift_reasons=reasons,
                   lift_info=dict(eng.lift_info) if best.shooting == "multiple" else {},
                   optima=optima)
    return _with_upstream(best, prob)
