"""Structure read from a model numerically: which states the outputs measure directly
(y_i = a·x_j + b) and which states are kinematic rates of others (ẋ_i = x_j). Used by the
model files (states from outputs) and by multiple shooting (nodes from the data)."""

from __future__ import annotations

import numpy as np


def probe_points(nx: int, nu: int, n: int = 3, seed: int = 0):
    """``n`` random (state, input) points at which a structural property is checked."""
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=nx), rng.normal(size=nu)) for _ in range(n)]


def measured_states(h, nx: int, nu: int, p: np.ndarray) -> dict[int, tuple[int, float]]:
    """State j → (output i, slope a) for every output y_i = a·x_j + b(p) (b may depend on the
    parameters, as an encoder offset does)."""
    import casadi as ca

    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    pv = ca.DM(p)
    y = h(x, u, pv)
    J = ca.Function("dh", [x, u], [ca.jacobian(y, x), y])
    pts = probe_points(nx, nu)
    vals = [(np.array(J(xx, uu)[0]), np.array(J(xx, uu)[1]).ravel(), xx) for xx, uu in pts]
    out: dict[int, tuple[int, float]] = {}
    for i in range(vals[0][0].shape[0]):
        rows = [v[0][i] for v in vals]
        nz = np.flatnonzero(np.abs(rows[0]) > 1e-12)
        if nz.size != 1 or not all(np.allclose(r, rows[0], rtol=1e-12, atol=1e-14) for r in rows):
            continue
        j, a = int(nz[0]), float(rows[0][nz[0]])
        offsets = [v[1][i] - a * v[2][j] for v in vals]
        if np.allclose(offsets, offsets[0], rtol=1e-10, atol=1e-12) and j not in out:
            out[j] = (i, a)
    return out


def rate_states(f, nx: int, nu: int, p: np.ndarray) -> dict[int, int]:
    """State j → state i for every kinematic pair ẋ_i = x_j."""
    import casadi as ca

    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    fx = ca.Function("fx", [x, u], [f(x, u, ca.DM(p))])
    pts = probe_points(nx, nu, seed=1)
    vals = [(np.array(fx(xx, uu)).ravel(), xx) for xx, uu in pts]
    out = {}
    for i in range(nx):
        for j in range(nx):
            if i != j and j not in out and all(abs(v[0][i] - v[1][j]) < 1e-12 for v in vals):
                out[j] = i
    return out
