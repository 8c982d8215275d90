"""Multiple shooting for the grey-box engine (:mod:`heli_id.solvers.greybox.engine`).

Far from the optimum, a lightly damped, unstable or nearly integrating model makes the
simulated output a wild function of the parameters; cutting each record into intervals, each
started from its own state (a node) with continuity as a constraint, takes that away (Bock &
Plitt 1984). What makes it work in practice is where the nodes start:

- **Nodes from the data.** States the outputs measure (y_i = a·x_j + b, detected numerically)
  come from the outputs; their kinematic rates (ẋ_i = x_j) from a local-quadratic
  (Savitzky–Golay) derivative of those outputs; any other state from simulating the interval
  before. Nodes and continuity defects are scaled by the data's spread. (Nodes from a
  simulation of a poor start put the lifted problem exactly where single shooting is lost.)
- **Interval** T = min(record / 30, 1/max(|Im λ|, Re λ)) with λ the eigenvalues of ∂f/∂x at
  the start along the data, between 20 samples and a quarter of the record, at most 60
  intervals per record.
- **Stage A**: the parameters alone with the nodes frozen at the data (a multi-step
  prediction fit, a few iterations), then **stage B**: the lifted problem, nodes free,
  continuity constraints. The engine then polishes by single shooting and takes the covariance
  from there.

:func:`lift_reasons` is the a-priori test of whether to lift at all (one simulation and one
Jacobian at the start).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np

from heli_id.solvers.metrics import fit_percent_columns
from heli_id.models.structure import measured_states, rate_states


# ------------------------------------------------------------------ nodes from the data
def local_slope(y: np.ndarray, dt: float, window: int) -> np.ndarray:
    """dy/dt by a least-squares line over ``window`` samples (Savitzky–Golay, orders 1 and 2
    give the same derivative at the centre), one-sided fits at the ends."""
    n = y.size
    m = max(1, min(window // 2, (n - 1) // 2))
    k = np.arange(-m, m + 1, dtype=float)
    kernel = k / (np.sum(k ** 2) * dt)
    out = np.empty(n)
    out[m:n - m] = np.correlate(y, kernel, mode="valid")
    for a, b in ((0, 2 * m + 1), (n - 2 * m - 1, n)):
        tt = np.arange(a, b) * dt
        slope = np.polyfit(tt, y[a:b], 1)[0]
        sl = slice(a, a + m) if a == 0 else slice(n - m, n)
        out[sl] = slope
    return out


def data_states(f, h, rec, p: np.ndarray, window: int) -> np.ndarray:
    """N×nx states from the data: measured ones from the outputs, their rates from a local
    derivative; NaN where the data say nothing."""
    import casadi as ca

    nx, nu = len(rec.x0), rec.u.shape[1]
    Xd = np.full((rec.t.size, nx), np.nan)
    meas = measured_states(h, nx, nu, p)
    y0 = np.array(h(np.zeros(nx), ca.DM(rec.u[0]), ca.DM(p))).ravel()
    for j, (i, a) in meas.items():
        Xd[:, j] = (rec.y[:, i] - y0[i]) / a
    for j, i in rate_states(f, nx, nu, p).items():
        if i in meas:
            Xd[:, j] = local_slope(Xd[:, i], rec.dt, window)
    return Xd


def _jacobian_fn(f, nx: int, nu: int):
    import casadi as ca

    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", f.size1_in(2))
    return ca.Function("dfdx", [x, u, p], [ca.jacobian(f(x, u, p), x)])


def eigen_scales(f, rec, Xd: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """(the fastest oscillating or growing rate max(|Im λ|, Re λ), the largest growth rate
    max Re λ ≥ 0) of ∂f/∂x at 50 points along the record (unknown states 0). Fast stable
    real modes (motor lags) contract: they do not limit the shooting interval."""
    nx, nu = len(rec.x0), rec.u.shape[1]
    A = _jacobian_fn(f, nx, nu)
    fast, grow = 0.0, 0.0
    for k in np.unique(np.linspace(0, rec.t.size - 1, 50).astype(int)):
        ev = np.linalg.eigvals(np.array(A(np.nan_to_num(Xd[k]), rec.u[k], p)))
        if np.all(np.isfinite(ev)):
            fast = max(fast, float(np.max(np.maximum(np.abs(ev.imag), ev.real))))
            grow = max(grow, float(ev.real.max()))
    return fast, grow


MAX_INTERVALS = 60


def interval_samples(rec, fastest: float) -> int:
    """T = min(record/30, 1/rate) for the fastest oscillating or growing rate, at least 20
    samples and at most a quarter of the record, and at most 60 intervals per record (the
    lifted problem's size)."""
    N = rec.t.size
    T = (rec.t[-1] - rec.t[0]) / 30
    if fastest > 0:
        T = min(T, 1.0 / fastest)
    lo = max(min(20, max(2, N // 4)), int(np.ceil(N / MAX_INTERVALS)))
    return int(np.clip(round(T / rec.dt), lo, max(lo, N // 4)))


# ------------------------------------------------------------------ should we lift?
def lift_reasons(prob, r0: np.ndarray, J0: np.ndarray, growth: float) -> list[str]:
    """Why single shooting from the start would be lost (empty: it should do): a non-finite
    simulation, an output the start simulates no better than its mean (fit ≤ 0 %), parameters
    that do not move the outputs at all (zero Jacobian columns), or a start model growing by
    more than 1e6 over a record."""
    if not (np.all(np.isfinite(r0)) and np.all(np.isfinite(J0))):
        return ["the simulation from the start is not finite"]
    out = []
    fits = output_fits(prob, r0)
    if np.any(fits <= 0):
        out.append("an output simulated from the start fits no better than its mean")
    cn = np.linalg.norm(J0, axis=0)
    if cn.size and np.any(cn <= 1e-8 * max(cn.max(), 1e-300)):
        out.append("parameters without effect on the outputs at the start")
    if growth > np.log(1e6):
        out.append("the start model grows by more than 1e6 over the record")
    return out


def output_fits(prob, r: np.ndarray) -> np.ndarray:
    """Fit % per output (all records) from weighted single-shooting residuals."""
    ny = prob.records[0].y.shape[1]
    W = prob.weights()
    E, Y = [], []
    k = 0
    for rec in prob.records:
        n = rec.t.size * ny
        E.append(r[k:k + n].reshape(rec.t.size, ny) / W)
        Y.append(rec.y)
        k += n
    E, Y = np.vstack(E), np.vstack(Y)
    return fit_percent_columns(E, Y - Y.mean(axis=0))


# ------------------------------------------------------------------ the lifted problem
class _Record:
    """One record cut into K intervals of M samples (the last one padded, weight 0), its data
    nodes and the interval functions (with sensitivities, and without)."""

    def __init__(self, eng, r: int, p: np.ndarray):
        from heli_id.solvers.compiled import record_loop
        from heli_id.solvers.greybox.sensitivity import sens_functions

        prob, dims = eng.problem, eng.dims
        rec = prob.records[r]
        self.rec, self.r = rec, r
        nx, nu, ny, npar = dims
        Xd0 = data_states(prob.f, prob.h, rec, p, 51)
        M = interval_samples(rec, eigen_scales(prob.f, rec, Xd0, p)[0])
        self.Xd = data_states(prob.f, prob.h, rec, p, int(np.clip(M // 5, 5, 101)) | 1)
        N = rec.t.size
        self.M, self.K = M, int(np.ceil(N / M))
        pad = self.K * M - N
        self.U = np.vstack([rec.u, np.repeat(rec.u[-1:], pad, axis=0)]).T
        W = prob.weights()
        self.Y = np.vstack([rec.y, np.zeros((pad, ny))]).reshape(self.K, M, ny)
        self.W = np.vstack([np.tile(W, (N, 1)), np.zeros((pad, ny))]).reshape(self.K, M, ny)
        step, out, self.nc = sens_functions(prob.f, prob.h, nx, nu, npar, ny, eng.fit_index,
                                            rec.dt, prob.substeps, nx)
        self.sens = record_loop(step, out, nx * (1 + self.nc), nu, npar, M, sens=True,
                                end=True)
        self.sim1 = record_loop(eng.step_function(rec.dt), prob.h, nx, nu, npar, M, sens=False,
                                end=True)
        free = np.flatnonzero(rec.x0_free)
        cols = eng.sensitivity_columns(r)
        self.x0_cols = cols[:free.size]      # z indices of the free initial states
        self.x0_free = free
        self.p_cols = cols[free.size:]       # z indices of the fitted parameters
        known = np.isfinite(self.Xd).any(axis=0)
        sc = np.full(nx, np.nan)
        sc[known] = np.nanstd(self.Xd[:, known], axis=0)
        S = self.fill(p, np.nan_to_num(self.Xd[0]))
        self.sc = np.where(np.isfinite(sc) & (sc > 0), sc, np.maximum(np.abs(S).max(axis=0),
                                                                        1e-3))

    def fill(self, p: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """K×nx node values: the data where they speak, else the interval before simulated."""
        M = self.M
        S = self.Xd[np.arange(self.K) * M].copy()
        S[0] = x0
        for k in range(1, self.K):
            miss = ~np.isfinite(S[k])
            if miss.any():
                x = np.where(np.isfinite(S[k - 1]), S[k - 1], 0.0)
                with np.errstate(all="ignore"):
                    xe = self.sim1(x, self.U[:, (k - 1) * M:k * M], p)[2]
                S[k, miss] = xe[miss] if np.all(np.isfinite(xe)) else 0.0
        return S

    def simulate(self, S: np.ndarray, p: np.ndarray):
        """Weighted residuals r[K, M, ny] and interval end states, without sensitivities."""
        K, M = self.K, self.M
        Y, XE = np.empty_like(self.Y), np.empty_like(S)
        for k in range(K):
            y, _, XE[k] = self.sim1(S[k], self.U[:, k * M:(k + 1) * M], p)
            Y[k] = y.T
        return (Y - self.Y) * self.W, XE

    def evaluate(self, S: np.ndarray, p: np.ndarray):
        """Weighted residuals r[K, M, ny], their sensitivities D[K, M, ny, nx + nfit] to each
        interval's [start state, fitted parameters], interval end states and theirs."""
        nx, nc, K, M = S.shape[1], self.nc, self.K, self.M
        S0 = np.zeros((nx, nc))
        S0[:, :nx] = np.eye(nx)
        ny = self.Y.shape[2]
        xa0 = S0.ravel(order="F")
        Y = np.empty_like(self.Y)
        D = np.empty((K, M, ny, nc))
        XE = np.empty((K, nx * (1 + nc)))
        for k in range(K):
            y, dy, XE[k] = self.sens(np.r_[S[k], xa0], self.U[:, k * M:(k + 1) * M], p)
            Y[k] = y.T
            # dY[:, m] is vec (column-major) of the ny×nc output sensitivity at sample m
            D[k] = dy.reshape(nc, ny, M, order="C").transpose(2, 1, 0)
        r = (Y - self.Y) * self.W
        D *= self.W[..., None]
        xe = XE[:, :nx]
        Se = XE[:, nx:].reshape(K, nc, nx).transpose(0, 2, 1)
        return r, D, xe, Se


class _Lifted:
    """The lifted least-squares problem over v = [z (the engine's scaled decision vector),
    scaled nodes of every record]: ½‖r(v)‖² subject to continuity d(v) = 0."""

    def __init__(self, eng, z0: np.ndarray):
        self.eng, self.scale = eng, eng.scale
        self.nz = z0.size
        pieces = self._pieces(z0)
        self.recs = [_Record(eng, r, p) for r, (p, _) in enumerate(pieces)]
        self.offsets, k = [], self.nz
        for R in self.recs:
            self.offsets.append(k)
            k += (R.K - 1) * R.Xd.shape[1]
        self.nv = k
        self.ncon = k - self.nz

    def _pieces(self, z):
        return self.eng.numeric_pieces(z * self.scale)

    def start(self, z: np.ndarray) -> np.ndarray:
        """v with the nodes from the data (the rest simulated with z's parameters)."""
        v = [z]
        for R, (p, x0) in zip(self.recs, self._pieces(z)):
            v.append((R.fill(p, x0)[1:] / R.sc).ravel())
        return np.concatenate(v)

    def nodes(self, v: np.ndarray):
        for R, off, (p, x0) in zip(self.recs, self.offsets, self._pieces(v[:self.nz])):
            nx = R.Xd.shape[1]
            S = np.vstack([x0, v[off:off + (R.K - 1) * nx].reshape(R.K - 1, nx) * R.sc])
            yield R, off, p, S

    def residual_jacobian_z(self, v: np.ndarray):
        """Residuals and their Jacobian over z alone, the nodes held (stage A)."""
        sc_z = self.scale
        rs, Js = [], []
        for R, off, p, S in self.nodes(v):
            nx, nf = S.shape[1], R.p_cols.size
            r, D, _, _ = R.evaluate(S, p)
            n_k = R.M * r.shape[2]
            Dm = D.reshape(R.K, n_k, nx + nf)
            jz = np.zeros((R.K * n_k, self.nz))
            jz[:, R.p_cols] = Dm[:, :, nx:].reshape(-1, nf) * sc_z[R.p_cols]
            jz[:n_k, R.x0_cols] = Dm[0][:, R.x0_free] * sc_z[R.x0_cols]
            rs.append(r.ravel())
            Js.append(jz)
        return np.concatenate(rs), np.vstack(Js)

    def linearize(self, v: np.ndarray) -> "Linearization":
        """Cost, the residuals' Jacobian compressed interval by interval (each block
        J_k = Q_k·R_k by QR, kept as R_k with Q_kᵀr_k: the same least-squares problem, JᵀJ
        never formed), the defects and their Jacobian C, over the scaled v (sparse: each
        interval couples its start and the parameters)."""
        sc_z = self.scale
        Jc, C = _Triplets(), _Triplets()
        rc: list[np.ndarray] = []
        cost, defects, row, crow = 0.0, [], 0, 0
        for R, off, p, S in self.nodes(v):
            nx, nf = S.shape[1], R.p_cols.size
            r, D, xe, Se = R.evaluate(S, p)
            cost += 0.5 * float(np.sum(r * r))
            n_k = R.M * r.shape[2]
            Dm, rk = D.reshape(R.K, n_k, nx + nf), r.reshape(R.K, n_k)
            for k in range(R.K):
                if k == 0:
                    idx = np.r_[R.p_cols, R.x0_cols]
                    Jk = np.hstack([Dm[0][:, nx:] * sc_z[R.p_cols],
                                    Dm[0][:, R.x0_free] * sc_z[R.x0_cols]])
                else:
                    idx = np.r_[R.p_cols, off + (k - 1) * nx + np.arange(nx)]
                    Jk = np.hstack([Dm[k][:, nx:] * sc_z[R.p_cols], Dm[k][:, :nx] * R.sc])
                Q, Rk = np.linalg.qr(Jk)
                Jc.add(crow + np.arange(Rk.shape[0]), idx, Rk)
                rc.append(Q.T @ rk[k])
                crow += Rk.shape[0]
            for k in range(R.K - 1):
                rows = row + np.arange(nx)
                C.add(rows, R.p_cols, Se[k][:, nx:] / R.sc[:, None] * sc_z[R.p_cols])
                if k == 0:
                    C.add(rows, R.x0_cols, Se[0][:, R.x0_free] / R.sc[:, None] * sc_z[R.x0_cols])
                else:
                    C.add(rows, off + (k - 1) * nx + np.arange(nx),
                          Se[k][:, :nx] * R.sc[None, :] / R.sc[:, None])
                C.add(rows, off + k * nx + np.arange(nx), -np.eye(nx))
                row += nx
            defects.append(((xe[:-1] - S[1:]) / R.sc).ravel())
        d = np.concatenate(defects) if defects else np.zeros(0)
        return Linearization(cost, Jc.matrix((crow, self.nv)), np.concatenate(rc), d,
                             C.matrix((self.ncon, self.nv)))

    def merit_parts(self, v: np.ndarray):
        """(cost, defects) without sensitivities (line-search trials)."""
        cost, defects = 0.0, []
        for R, off, p, S in self.nodes(v):
            r, xe = R.simulate(S, p)
            cost += 0.5 * float(np.sum(r * r))
            defects.append(((xe[:-1] - S[1:]) / R.sc).ravel())
        return cost, np.concatenate(defects) if defects else np.zeros(0)


class _Triplets:
    """Dense blocks gathered into one sparse matrix (duplicates summed)."""

    def __init__(self):
        self.i, self.j, self.v = [], [], []

    def add(self, rows, cols, block):
        rows, cols = np.asarray(rows), np.asarray(cols)
        if rows.size and cols.size:
            self.i.append(np.repeat(rows, cols.size))
            self.j.append(np.tile(cols, rows.size))
            self.v.append(np.asarray(block, float).ravel())

    def matrix(self, shape):
        import scipy.sparse as sp

        if not self.i:
            return sp.csc_matrix(shape)
        return sp.coo_matrix((np.concatenate(self.v), (np.concatenate(self.i),
                                                       np.concatenate(self.j))),
                             shape=shape).tocsc()


class Linearization(NamedTuple):
    """An equality-constrained least-squares problem linearised at v: cost ½‖r‖², a
    Jacobian J (any row-compression of it: only ‖J·s + r‖ up to a constant matters), the
    constraints' values d and their Jacobian C (sparse)."""

    cost: float
    J: Any
    r: np.ndarray
    d: np.ndarray
    C: Any


def kkt_step(lin: Linearization, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """The damped Gauss–Newton step of the constrained problem: min ½‖J·s + r‖² + ½μ‖D·s‖²
    subject to C·s = −d (D the Jacobian's column norms, Marquardt's scaling), and the
    multipliers λ. Solved as the augmented (Björck) system

        [ −I   J     0  ] [e]   [−r]
        [ Jᵀ   μD²   Cᵀ ] [s] = [ 0]      (e = J·s + r)
        [ 0    C     0  ] [λ]   [−d]

    by sparse LU: its conditioning is that of J, not of JᵀJ (which is never formed)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    J, C = sp.csc_matrix(lin.J), sp.csc_matrix(lin.C)
    m, n = J.shape
    dg = np.asarray(J.multiply(J).sum(axis=0)).ravel()
    dg[dg <= 0] = 1e-12 * max(dg.max(initial=0.0), 1.0)
    rhs = -np.concatenate([lin.r, np.zeros(n), lin.d])

    def solve(eps):
        K = sp.bmat([[-sp.identity(m), J, None],
                     [J.T, sp.diags(mu * dg + eps), C.T],
                     [None, C, sp.diags(np.full(C.shape[0], -eps)) if eps else None]],
                    format="csc")
        return splu(K).solve(rhs)

    try:
        sol = solve(0.0)
    except RuntimeError:                      # singular: regularise the constraints' block
        try:
            sol = solve(1e-12)
        except RuntimeError:                  # still singular (a model giving NaN): no step,
            sol = np.full(m + n + C.shape[0], np.nan)                       # the caller stops
    return sol[m:m + n], sol[m + n:]


def constrained_gauss_newton(linearize: Callable[[np.ndarray], Linearization],
                             merit: Callable[[np.ndarray], tuple[float, np.ndarray]],
                             v: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int,
                             handover: Callable[[np.ndarray, float], bool] | None = None):
    """Generalised Gauss–Newton on min ½‖r(v)‖² subject to d(v) = 0, steps from
    :func:`kkt_step`, an ℓ1 merit line search, the first ``lo.size`` entries of v kept within
    [lo, hi]. ``linearize(v)`` gives the :class:`Linearization`, ``merit(v)`` the (cost,
    defects) alone (the line search's trials); ``handover(v, cost)`` may stop early.
    Returns (v, status, iterations)."""
    nb = lo.size
    lin = linearize(v)
    rho, mu = 1.0, 1e-8
    for it in range(1, max_iter + 1):
        dv, lam = kkt_step(lin, mu)
        if not np.all(np.isfinite(dv)):
            return v, "failed", it
        f, d = lin.cost, lin.d
        rho = max(rho, 1.5 * float(np.abs(lam).max(initial=0.0)))
        phi0 = f + rho * np.abs(d).sum()
        slope = (lin.J.T @ lin.r) @ dv - rho * np.abs(d).sum()
        a = 1.0
        while a >= 1e-8:
            vt = v + a * dv
            vt[:nb] = np.clip(vt[:nb], lo, hi)
            with np.errstate(all="ignore"):
                ft, dt = merit(vt)
            if np.isfinite(ft) and np.all(np.isfinite(dt)) and \
                    ft + rho * np.abs(dt).sum() <= phi0 + 1e-4 * a * min(slope, 0.0):
                break
            a *= 0.5
        if a < 1e-8:
            mu = max(mu * 100, 1e-6)
            if mu > 1e6:
                return v, "line search failed", it
            continue
        mu = max(mu / 10, 1e-12) if a == 1.0 else min(mu * 10, 1e6)
        f_old, v = f, vt
        lin = linearize(v)
        if handover is not None and handover(v, lin.cost):
            return v, "handed over", it
        if np.abs(lin.d).max(initial=0.0) < 1e-9 and abs(f_old - lin.cost) <= 1e-10 * lin.cost:
            return v, "converged", it
    return v, "max_iter", max_iter


def lifted_solve(eng, z0: np.ndarray, max_iter: int = 100) -> tuple[np.ndarray, str, int,
                                                                      dict[str, Any]]:
    """Stage A (z with the nodes frozen at the data), then stage B (the lifted problem).
    Returns the scaled decision vector z, the status, the iterations and what was done."""
    from heli_id.solvers.lm import levenberg_marquardt

    lo, hi = eng.scaled_bounds()
    L = _Lifted(eng, z0)
    info: dict[str, Any] = {"interval_samples": [R.M for R in L.recs],
                            "intervals": [R.K for R in L.recs]}
    v0 = L.start(z0)
    nodes = v0[L.nz:]

    def rj(z):
        return L.residual_jacobian_z(np.concatenate([z, nodes]))

    with np.errstate(all="ignore"):
        A = levenberg_marquardt(rj, lambda z: rj(z)[0], z0, lo, hi, max_iter=30, ftol=1e-6)
    z = A.x if np.all(np.isfinite(A.x)) else z0
    info["stage_a"] = f"{A.status}, {A.iterations} iterations"
    if L.ncon == 0:
        return z, A.status, A.iterations, info

    def handover(v, f):
        """Single shooting at v's z costs within 1 % of the lifted cost: it takes over."""
        with np.errstate(all="ignore"):
            r = eng.residual(v[:L.nz] * eng.scale)
        css = 0.5 * float(r @ r) if np.all(np.isfinite(r)) else np.inf
        return bool(np.isfinite(css) and abs(css - f) <= 0.01 * max(f, 1e-300))

    v, status, it = constrained_gauss_newton(L.linearize, L.merit_parts, L.start(z), lo, hi,
                                             max_iter, handover)
    info["stage_b"] = f"{status}, {it} iterations"
    return v[:L.nz], status, A.iterations + it, info
