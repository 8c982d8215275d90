"""Grey-box fitting of a CasADi model to logged records (the dynamic experiments).

The model is one CasADi function ẋ = f(x, u, p) with outputs y = h(x, u, p) (from
:mod:`heli_id.models`). Each record is integrated with a fixed-step RK4 matched to its sample
time, the measured input held over each sample and entering the integrator as a parameter.
Unknowns are the fitted model parameters (shared by all records, or local: one value per
record), and each record's free initial states.

Cost: ½·Σ_records Σ_k ‖w ⊙ (h(x_k, u_k, p) − y_k)‖².

- ``shooting="single"``: x_k comes from simulating the record from its initial state; the
  residuals' Jacobian comes from forward sensitivities propagated with the state through the
  same RK4 step (one pass, no AD through the long graph), handed to IPOPT by a callback.
- ``shooting="multiple"``: each record is cut into intervals; every interval starts from its
  own state variable and continuity x_end(interval j) = s_{j+1} is a constraint. Long or lightly
  damped records are then no longer a badly nonlinear function of the initial state
  (Bock & Plitt 1984; Ljung, System Identification §12).

Both are solved by IPOPT with the Gauss-Newton Hessian of the Lagrangian, JᵀJ of the
residuals (constraint curvature dropped), with bounds keeping physical parameters positive;
variables are scaled by their starting values. The covariance comes from the final Jacobian of
the single-shooting residuals at the solution (s²·(JᵀJ)⁻¹) and the result is the same
:class:`FitResult` as every other fit, with the residual tests attached.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from heli_id.errors import FitError
from heli_id.fitting.nonlinear import deterministic_starts
from heli_id.fitting.result import FitResult, build_result


@dataclass
class GreyBoxRecord:
    """One record: uniform times t (N), inputs u (N×nu), measured outputs y (N×ny)."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x0: np.ndarray                       # initial state guess (all states)
    x0_free: Sequence[bool]              # which initial states are estimated
    label: str = ""

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


@dataclass
class GreyBoxProblem:
    """What to fit. ``param_names`` name the model's p vector; ``fit`` the fitted subset with
    starting values; ``local`` those of them that take one value per record."""

    f: Any                               # casadi Function (x, u, p) -> xdot (first output)
    h: Any                               # casadi Function (x, u, p) -> y
    param_names: Sequence[str]
    values: dict[str, float]             # fixed values and starting values
    fit: Sequence[str]
    units: dict[str, str]
    records: list[GreyBoxRecord]
    local: Sequence[str] = ()
    lower: dict[str, float] = field(default_factory=dict)
    upper: dict[str, float] = field(default_factory=dict)
    state_names: Sequence[str] = ()
    state_units: Sequence[str] = ()
    output_weights: np.ndarray | None = None
    substeps: int = 1
    upstream_se: dict[str, float] = field(default_factory=dict)   # fixed params' stderrs


@dataclass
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
    # residuals r(w) of the decision vector (for the report's cost slices)
    residual: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    n_params: int = 0                    # model parameters among result.names (then x0s)

    def slices(self):
        """The cost along each fitted model parameter, the others held at the estimate."""
        from heli_id.fitting.profiles import slices

        r = self.result
        return slices(self.residual, r.values, r.stderr, r.names, range(self.n_params), r.ssr,
                      r.s2)


def _rk4(f, nx, nu, npar, dt, substeps):
    from heli_id.models.integrate import rk4

    return rk4(f, nx, nu, npar, dt, substeps, name="F")


def _sens_functions(f, h, nx, nu, npar, ny, fit_idx, dt, substeps, n_x0):
    """Forward sensitivities through the RK4 step: S = ∂x/∂[x_start, p_fit] is propagated with
    the state, S⁺ = (∂F/∂x)·S + [0, ∂F/∂p_fit], so one pass gives the outputs and their exact
    Jacobian (no AD through the long graph). Returns (step map factory, output map)."""
    import casadi as ca

    F = _rk4(f, nx, nu, npar, dt, substeps)
    nc = n_x0 + len(fit_idx)
    x = ca.SX.sym("x", nx)
    S = ca.SX.sym("S", nx, nc)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", npar)
    xn = F(x, u, p)
    A = ca.jacobian(xn, x)
    Bp = ca.jacobian(xn, p)
    Bf = ca.horzcat(ca.SX.zeros(nx, n_x0), *[Bp[:, i] for i in fit_idx])
    Sn = ca.mtimes(A, S) + Bf
    step = ca.Function("sens_step", [ca.vertcat(x, ca.vec(S)), u, p],
                       [ca.vertcat(xn, ca.vec(Sn))])
    yv = h(x, u, p)
    Hx = ca.jacobian(yv, x)
    Hp = ca.jacobian(yv, p)
    Hf = ca.horzcat(ca.SX.zeros(ny, n_x0), *[Hp[:, i] for i in fit_idx])
    dY = ca.mtimes(Hx, S) + Hf
    out = ca.Function("sens_out", [ca.vertcat(x, ca.vec(S)), u, p], [yv, ca.vec(dY)])
    return step, out, nc


def _sens_record_function(step, out, nxa, nu, npar, N):
    """One Function (x_a0, U, P) -> (Y, dY) over a whole record: the states stay inside."""
    import casadi as ca

    xa0 = ca.MX.sym("xa0", nxa)
    U = ca.MX.sym("U", nu, N)
    P = ca.MX.sym("P", npar, N)
    Xa = step.mapaccum("sim", N - 1)(xa0, U[:, :-1], P[:, :-1])
    Y, dY = out.map(N)(ca.horzcat(xa0, Xa), U, P)
    return ca.Function("record_sens", [xa0, U, P], [Y, dY])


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
        for r, rec in enumerate(prob.records):
            for i, free in enumerate(rec.x0_free):
                if free:
                    names.append(f"x0.{sn[i]}" + (f"[{r}]" if R > 1 else ""))
                    units.append(su[i]); x0v.append(rec.x0[i]); lo.append(-np.inf); hi.append(np.inf)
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
            step, out, nc = _sens_functions(self.prob.f, self.prob.h, self.nx, self.nu,
                                            self.npar, self.ny, self.fit_idx, dt,
                                            self.prob.substeps, n_x0)
            fn = _sens_record_function(step, out, self.nx * (1 + nc), self.nu, self.npar, N)
            self.funcs[key] = (fn, nc)
        return self.funcs[key]

    def __call__(self, w: np.ndarray):
        w = np.asarray(w, float).ravel()
        if self.cache[0] is not None and np.array_equal(self.cache[0], w):
            return self.cache[1], self.cache[2]
        import casadi as ca

        prob, lay = self.prob, self.lay
        rs, Js = [], []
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
            P = np.tile(p, (N, 1)).T
            Y, dY = fn(xa0, rec.u.T, P)
            Y = np.array(Y); dY = np.array(dY)
            W = prob.output_weights if prob.output_weights is not None else np.ones(self.ny)
            W = np.asarray(W, float)
            rs.append(((Y - rec.y.T) * W[:, None]).ravel(order="F"))
            # dY[:, k] is vec (column-major) of the ny×nc output sensitivity at sample k
            D = dY.reshape(nc, self.ny, N, order="C")       # [c, i, k]
            D = np.transpose(D, (2, 1, 0)) * W[None, :, None]  # [k, i, c]
            Jr = np.zeros((N * self.ny, len(lay.names)))
            Dm = D.reshape(N * self.ny, nc)
            for c, wi in enumerate(self.cols[r]):
                Jr[:, wi] += Dm[:, c]
            Js.append(Jr)
        rv, Jv = np.concatenate(rs), np.vstack(Js)
        self.cache = (w.copy(), rv, Jv)
        return rv, Jv


def _callbacks(ev: _SensEval, scale: np.ndarray):
    """CasADi callbacks r(z) with an exact Jacobian for IPOPT (z = w / scale)."""
    import casadi as ca

    n = scale.size
    m = sum(r.t.size * r.y.shape[1] for r in ev.prob.records)

    class Jac(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("jac_res", {})

        def get_n_in(self): return 2
        def get_n_out(self): return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1) if i == 0 else ca.Sparsity.dense(m, 1)

        def get_sparsity_out(self, i): return ca.Sparsity.dense(m, n)

        def eval(self, arg):
            z = np.array(arg[0]).ravel()
            return [ev(z * scale)[1] * scale]

    class Res(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.jac = Jac()
            self.construct("res", {"enable_fd": False})

        def get_n_in(self): return 1
        def get_n_out(self): return 1
        def get_sparsity_in(self, i): return ca.Sparsity.dense(n, 1)
        def get_sparsity_out(self, i): return ca.Sparsity.dense(m, 1)

        def eval(self, arg):
            z = np.array(arg[0]).ravel()
            return [ev(z * scale)[0]]

        def has_jacobian(self): return True

        def get_jacobian(self, name, inames, onames, opts):
            return self.jac

    return Res()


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


class _Engine:
    """One problem's solvers (single and multiple shooting) and the finishing of a solution
    into a :class:`GreyBoxFit`."""

    def __init__(self, prob: GreyBoxProblem, interval: float, max_iter: int):
        import casadi as ca

        self.prob, self.interval, self.max_iter = prob, interval, max_iter
        self.lay = _Layout(prob)
        nx, nu = len(prob.records[0].x0), prob.records[0].u.shape[1]
        npar = len(prob.param_names)
        self.F = {rec.dt: _rk4(prob.f, nx, nu, npar, rec.dt, prob.substeps)
                  for rec in prob.records}
        self.ev = _SensEval(prob, self.lay)
        self.z = ca.MX.sym("z", len(self.lay.names))
        self.callback = _callbacks(self.ev, self.lay.scale)   # must outlive the solvers
        self.r_ss = self.callback(self.z)

    def solve(self, z0: np.ndarray, shooting: str) -> GreyBoxFit:
        if shooting == "single":
            zs, status, iters = _ipopt_ls(self.z, self.r_ss, None, z0, self.lay, self.max_iter)
        else:
            zs, status, iters = _multiple_shooting(self.prob, self.lay, self.F, z0,
                                                   self.interval, self.max_iter)
        return self.finish(zs, status, iters, shooting)

    def _at_bounds(self, wv) -> list[str]:
        lay = self.lay
        return [n for n, v, a, b in zip(lay.names, wv, lay.lo, lay.hi)
                if (np.isfinite(a) and v - a < 1e-6 * max(abs(v), 1e-12)) or
                (np.isfinite(b) and b - v < 1e-6 * max(abs(v), 1e-12))]

    def simulate(self, wv):
        """Simulated outputs, states and initial states of every record at w."""
        import casadi as ca

        preds, states, x0s = [], [], []
        for rec, (p, x0) in zip(self.prob.records, self.lay.pieces(ca.DM(wv))):
            p = np.array(ca.evalf(p)).ravel()
            x0 = np.array(ca.evalf(x0)).ravel()
            N = rec.t.size
            X = np.array(self.F[rec.dt].mapaccum(N - 1)(x0, rec.u[:-1].T, np.tile(p, (N - 1, 1)).T))
            Xall = np.column_stack([x0, X]).T
            Y = np.array(self.prob.h.map(N)(Xall.T, rec.u.T, np.tile(p, (N, 1)).T)).T
            preds.append(Y); states.append(Xall); x0s.append(x0)
        return preds, states, x0s

    def finish(self, zs, status: str, iters: int, shooting: str) -> GreyBoxFit:
        lay, prob = self.lay, self.prob
        wv = zs * lay.scale
        r, J = self.ev(wv)              # J = d r / d w
        res = build_result(lay.names, lay.units, wv, -r, -J,
                           method=f"CasADi/IPOPT Gauss-Newton, {shooting} shooting",
                           success=status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
                           message=status, nfev=iters, at_bound=self._at_bounds(wv))
        preds, states, x0s = self.simulate(wv)
        idx: dict[str, list[int]] = {}
        for i, n in enumerate(lay.names[:lay.n_par]):
            idx.setdefault(n.split("[")[0], []).append(i)
        vals: dict[str, Any] = {
            base: (wv[ii[0]] if len(ii) == 1 and base in lay.glob or len(prob.records) == 1
                   else [float(wv[i]) for i in ii]) for base, ii in idx.items()}
        return GreyBoxFit(res, preds, states, vals, x0s, shooting, iters, status, idx,
                          residual=lambda w: self.ev(w)[0], n_params=lay.n_par)

    def restarts(self, best: GreyBoxFit, z0, shooting: str, n: int, poor) -> GreyBoxFit:
        """Deterministic starts of the model parameters around z0; the best acceptable."""
        lay = self.lay
        k = lay.n_par
        lo = np.where(np.isfinite(lay.lo), lay.lo / lay.scale, -np.inf)[:k]
        hi = np.where(np.isfinite(lay.hi), lay.hi / lay.scale, np.inf)[:k]
        cands = [best]
        for s in deterministic_starts(z0[:k], n, lower=lo, upper=hi, spread=3.0):
            zz = z0.copy()
            zz[:k] = s
            try:
                cands.append(self.solve(zz, shooting))
            except RuntimeError:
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
    try:
        G = -np.linalg.solve(Jt.T @ Jt, Jt.T @ (-Ju))
    except np.linalg.LinAlgError:
        return g
    extra = G @ np.diag([ups[n] ** 2 for n in names]) @ G.T
    cov = g.result.covariance + extra
    res = replace(g.result, covariance=cov, stderr=np.sqrt(np.clip(np.diag(cov), 0, None)))
    return replace(g, result=res, upstream_cov=extra)


def _default_poor(g: GreyBoxFit) -> bool:
    return not g.result.success or not np.isfinite(g.result.ssr)


def fit_greybox(prob: GreyBoxProblem, *, shooting: str = "auto", interval: float = 2.0,
                max_iter: int = 200, restarts: int = 6,
                poor: Callable[[GreyBoxFit], bool] | None = None) -> GreyBoxFit:
    """Fit ``prob``; see the module docstring. ``interval`` is the multiple-shooting interval
    [s]; ``shooting="auto"`` solves by single shooting (exact forward sensitivities) and lifts
    to multiple shooting when that solution is poor (not converged)."""
    _check_records(prob)
    poor = poor or _default_poor
    eng = _Engine(prob, interval, max_iter)
    mode = "single" if shooting == "auto" else shooting
    z0 = eng.lay.start / eng.lay.scale
    best = eng.solve(z0, mode)
    if shooting == "auto" and poor(best):
        # a long or lightly damped record makes single shooting a badly nonlinear problem:
        # lift it (multiple shooting) before trying other starts
        mode = "multiple"
        ms = eng.solve(z0, mode)
        if not poor(ms) or ms.result.ssr < best.result.ssr:
            best = ms
    if poor(best) and restarts > 0:
        best = eng.restarts(best, z0, mode, restarts, poor)
    return _with_upstream(best, prob)


def _ipopt_opts(max_iter: int, hess):
    return {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-10,
            "ipopt.acceptable_tol": 1e-7, "hess_lag": hess}


def _gn_hessian(x, p, r, g_dim):
    """Gauss-Newton Hessian of the Lagrangian: lam_f·JᵀJ (constraint curvature dropped)."""
    import casadi as ca

    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g_dim)
    J = ca.jacobian(r, x)
    H = lam_f * ca.mtimes(J.T, J)
    return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])


def _ipopt_ls(z, r, g, z0, lay, max_iter):
    import casadi as ca

    p = ca.MX.sym("p", 0)
    f = 0.5 * ca.sumsqr(r)
    nlp = {"x": z, "f": f}
    gd = 0
    if g is not None:
        nlp["g"] = g
        gd = g.shape[0]
    solver = ca.nlpsol("gb", "ipopt", nlp, _ipopt_opts(max_iter, _gn_hessian(z, p, r, gd)))
    lbx = np.where(np.isfinite(lay.lo), lay.lo / lay.scale, -np.inf)
    ubx = np.where(np.isfinite(lay.hi), lay.hi / lay.scale, np.inf)
    kw = dict(x0=z0, lbx=lbx, ubx=ubx)
    if g is not None:
        kw.update(lbg=0, ubg=0)
    sol = solver(**kw)
    st = solver.stats()
    return np.array(sol["x"]).ravel(), st["return_status"], int(st.get("iter_count", 0))


def _multiple_shooting(prob, lay, F_cache, z0, interval, max_iter):
    """Lifted problem: interval start states as extra variables, continuity constraints."""
    import casadi as ca

    nz = len(lay.names)
    z = ca.MX.sym("z", nz)
    w = z * ca.DM(lay.scale)
    pieces = lay.pieces(w)
    extra, extra0, extra_scale = [], [], []
    res, cons = [], []
    for rec, (p, x0) in zip(prob.records, pieces):
        F = F_cache[rec.dt]
        N = rec.t.size
        M = max(2, int(round(interval / rec.dt)))
        starts = list(range(0, N - 1, M))
        # initial guess of interval states: simulate from the start
        pn = np.array(ca.evalf(ca.substitute(p, z, ca.DM(z0)))).ravel()
        xn = np.array(ca.evalf(ca.substitute(x0, z, ca.DM(z0)))).ravel()
        Xg = np.array(F.mapaccum(N - 1)(xn, rec.u[:-1].T, np.tile(pn, (N - 1, 1)).T))
        Xg = np.column_stack([xn, Xg])
        s_prev_end = None
        Ys = []
        for j, a in enumerate(starts):
            b = min(a + M, N - 1)
            if j == 0:
                s = x0
            else:
                sc = np.maximum(np.abs(Xg[:, a]), 1e-2)
                sv = ca.MX.sym(f"s{j}", Xg.shape[0])
                extra.append(sv); extra0.append(Xg[:, a] / sc); extra_scale.append(sc)
                s = sv * ca.DM(sc)
                cons.append(s_prev_end - s)
            X = F.mapaccum(b - a)(s, ca.DM(rec.u[a:b].T), ca.repmat(p, 1, b - a))
            Xseg = ca.horzcat(s, X[:, :-1]) if b < N - 1 else ca.horzcat(s, X)
            Ys.append(prob.h.map(Xseg.shape[1])(Xseg, ca.DM(rec.u[a:a + Xseg.shape[1]].T),
                                               ca.repmat(p, 1, Xseg.shape[1])))
            s_prev_end = X[:, -1]
        Y = ca.horzcat(*Ys)
        Wt = prob.output_weights if prob.output_weights is not None else np.ones(rec.y.shape[1])
        res.append(ca.vec((Y - ca.DM(rec.y.T)) * ca.DM(np.asarray(Wt, float))))
    allx = ca.vertcat(z, *extra)
    r = ca.vertcat(*res)
    g = ca.vertcat(*cons) if cons else None
    p0 = ca.MX.sym("p", 0)
    nlp = {"x": allx, "f": 0.5 * ca.sumsqr(r)}
    if g is not None:
        nlp["g"] = g
    solver = ca.nlpsol("gbms", "ipopt", nlp,
                       _ipopt_opts(max_iter, _gn_hessian(allx, p0, r, 0 if g is None else g.shape[0])))
    lbx = np.concatenate([np.where(np.isfinite(lay.lo), lay.lo / lay.scale, -np.inf),
                          np.full(sum(e.shape[0] for e in extra), -np.inf)])
    ubx = np.concatenate([np.where(np.isfinite(lay.hi), lay.hi / lay.scale, np.inf),
                          np.full(sum(e.shape[0] for e in extra), np.inf)])
    x_init = np.concatenate([z0] + extra0) if extra0 else z0
    kw = dict(x0=x_init, lbx=lbx, ubx=ubx)
    if g is not None:
        kw.update(lbg=0, ubg=0)
    sol = solver(**kw)
    st = solver.stats()
    return np.array(sol["x"]).ravel()[:nz], st["return_status"], int(st.get("iter_count", 0))
