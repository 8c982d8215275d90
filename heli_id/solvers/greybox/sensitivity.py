"""Exact forward sensitivities through fixed-step RK4 (the grey-box engine's numbers).

S = ∂x/∂[x_start, p_fit] is propagated with the state through the very RK4 step that
simulates, S⁺ = (∂F/∂x)·S + [0, ∂F/∂p_fit], so one pass gives the outputs and their exact
Jacobian, without automatic differentiation through the long graph. The step and output
functions are SX (one flat expression each); whole records and shooting intervals are loops
over them (:mod:`heli_id.solvers.compiled`).
"""

from __future__ import annotations


def rk4_step(f, nx, nu, npar, dt, substeps):
    from heli_id.models.integrate import rk4

    return rk4(f, nx, nu, npar, dt, substeps, name="F")


def sens_functions(f, h, nx, nu, npar, ny, fit_idx, dt, substeps, n_x0):
    """Forward sensitivities through the RK4 step: S = ∂x/∂[x_start, p_fit] is propagated with
    the state, S⁺ = (∂F/∂x)·S + [0, ∂F/∂p_fit], so one pass gives the outputs and their exact
    Jacobian (no AD through the long graph). Returns (step map factory, output map)."""
    import casadi as ca

    F = rk4_step(f, nx, nu, npar, dt, substeps)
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
