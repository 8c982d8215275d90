"""Fixed-step integration shared by every model: RK4 over one sample time with the inputs
held (zero-order hold), built once as a CasADi function of (x, u, p)."""

from __future__ import annotations


def rk4(f, nx: int, nu: int, npar: int, dt: float, substeps: int = 1, name: str = "rk4"):
    """CasADi Function F(x, u, p) -> x after ``dt`` for ẋ = f(x, u, p) (first output of f)."""
    import casadi as ca

    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", npar)

    def rhs(xx):
        out = f(xx, u, p)
        return out[0] if isinstance(out, (list, tuple)) else out
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = rhs(xk)
        k2 = rhs(xk + h / 2 * k1)
        k3 = rhs(xk + h / 2 * k2)
        k4 = rhs(xk + h * k3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [x, u, p], [xk])
