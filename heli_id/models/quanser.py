"""The Quanser 3-DOF helicopter (``spec/rigs-3dof.md``) as one CasADi definition.

States x = [p, e, λ, p', e', λ'] (rad, rad/s), inputs u = [Vf, Vb] (V), Vs = Vf + Vb,
Vd = Vf − Vb. Thrust per motor F = Kf·(V − Vdz) beyond a dead band Vdz (0 in the spec's
model). Geometry lp, lh, lc [m], masses mp (one motor), mc [kg].

    Jp·p'' = L1·Vd − Bp·p'                       L1 = lp·Kf
    Je·e'' = L2·cos(e − ec) + L3·Vs·cos p − Be·e'  L2 = g·(mc·lc − 2·mp·lh),  L3 = lh·Kf
    Jλ·λ'' = L4·Vs·cos e·sin p − Bλ·λ'           L4 = −lh·Kf

(Vs, Vd here are the effective voltages beyond the dead band; ec the centre-of-gravity offset
angle elevation-static identifies, 0 in the spec's model.) The damping terms B are zero in
the spec's model; the virtual rig gives them small values so that its oscillations decay as a
real rig's do. Point-mass inertias Jp = 2·mp·lp², Je = mc·lc² + 2·mp·lh²,
Jλ = mc·lc² + 2·mp·(lh² + lp²). Equilibrium at p = e = 0: Vd* = 0, Vs0 = −L2·cos(ec)/L3; linearised,
p'' = K1·Ṽd, e'' = K2·Ṽs, λ'' = K3·p with K1 = L1/Jp, K2 = L3/Je, K3 = L4·Vs0/Jλ.

The encoders (:func:`encoder_model`) read pitch and travel as they are and the elevation from
the arm resting on the table: elev = e − e_offset (e_offset: fit encoder-offset).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Mapping

import numpy as np

from heli_id.constants import GRAVITY

STATES = ("pitch", "elev", "travel", "pitch_rate", "elev_rate", "travel_rate")
INPUTS = ("v_f", "v_b")
PARAMS = ("K_f", "l_c", "l_h", "l_p", "m_c", "m_p", "g", "J_p", "J_e", "J_lambda", "V_dz",
          "B_p", "B_e", "B_lambda", "e_c")
#: the encoders' outputs (:func:`encoder_model`)
OUTPUTS = ("pitch", "elev", "travel")
from heli_id.io.schema import QUANSER_POSITIVE as POSITIVE, QUANSER_UNITS as UNITS  # noqa: E402,F401
# the geometry the course uses in both lab reports (reproduces both reports' Kf)
COURSE_GEOMETRY = {"l_c": 0.46, "l_h": 0.66, "l_p": 0.175, "m_c": 1.92, "m_p": 0.72}
GEOMETRY_KEYS = ("l_c", "l_h", "l_p", "m_c", "m_p")


def constants(v: Mapping[str, float]) -> dict[str, float]:
    g = v.get("g", GRAVITY)
    L1 = v["l_p"] * v["K_f"]
    L2 = g * (v["m_c"] * v["l_c"] - 2 * v["m_p"] * v["l_h"])
    L3 = v["l_h"] * v["K_f"]
    L4 = -v["l_h"] * v["K_f"]
    return {"L1": L1, "L2": L2, "L3": L3, "L4": L4}


def point_mass_inertias(v: Mapping[str, float]) -> dict[str, float]:
    mp, mc, lp, lh, lc = v["m_p"], v["m_c"], v["l_p"], v["l_h"], v["l_c"]
    return {"J_p": 2 * mp * lp ** 2, "J_e": mc * lc ** 2 + 2 * mp * lh ** 2,
            "J_lambda": mc * lc ** 2 + 2 * mp * (lh ** 2 + lp ** 2)}


def kf_from_hover(vs0: float, geom: Mapping[str, float], g: float = GRAVITY) -> float:
    """Kf from the hover voltage: Vs0 = −L2/L3  ⇒  Kf = −g·(mc·lc − 2·mp·lh)/(lh·Vs0)."""
    return -g * (geom["m_c"] * geom["l_c"] - 2 * geom["m_p"] * geom["l_h"]) / (geom["l_h"] * vs0)


def gains(v: Mapping[str, float]) -> dict[str, float]:
    """K1, K2, K3 and Vs0 of the linearised model at p = e = 0."""
    c = constants(v)
    vs0 = -c["L2"] * np.cos(v.get("e_c", 0.0)) / c["L3"]
    return {"K1": c["L1"] / v["J_p"], "K2": c["L3"] / v["J_e"],
            "K3": c["L4"] * vs0 / v["J_lambda"], "V_s0": vs0}


def complete(v: Mapping[str, float]) -> dict[str, float]:
    out = {"g": GRAVITY, "V_dz": 0.0, "B_p": 0.0, "B_e": 0.0, "B_lambda": 0.0, "e_c": 0.0}
    out.update(v)
    missing = [k for k in PARAMS if k not in out and k not in ("J_p", "J_e", "J_lambda")]
    if missing:
        from heli_id.errors import InputError

        raise InputError(f"the Quanser model needs {', '.join(missing)}")
    for k, val in point_mass_inertias(out).items():
        out.setdefault(k, val)
    return out


def param_vector(v: Mapping[str, float]) -> np.ndarray:
    c = complete(v)
    return np.array([float(c[k]) for k in PARAMS])


def open_loop(F, p, x0, U, e_rest: float | None = None) -> np.ndarray:
    """The states (n×6) from ``x0`` driven by the voltages ``U`` (n×2), ``F(x, u, p)`` one
    sample's step (:func:`step`), all n in one CasADi call (``mapaccum``); ``e_rest``: the
    table that stops the arm (e held there, its rate no longer downwards), None: free."""
    import casadi as ca

    n = U.shape[0]
    if n < 2:
        return np.atleast_2d(x0)[:n]
    xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    xn = F(xs, us, ca.DM(p))
    if e_rest is not None:
        below = xn[1] < e_rest
        xn = ca.vertcat(xn[0], ca.if_else(below, e_rest, xn[1]), xn[2], xn[3],
                        ca.if_else(below, ca.fmax(xn[4], 0.0), xn[4]), xn[5])
    run = ca.Function("quanser_run_step", [xs, us], [xn]).mapaccum("quanser_run", n - 1)
    X = np.empty((n, 6))
    X[0] = x0
    X[1:] = np.array(run(ca.DM(x0), ca.DM(U[:-1].T))).T
    return X


@lru_cache(maxsize=4)
def dynamics():
    """CasADi Function f(x[6], u[2], p) -> x'."""
    import casadi as ca

    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 2)
    p = ca.SX.sym("p", len(PARAMS))
    P = {k: p[i] for i, k in enumerate(PARAMS)}
    pit, el, tr, dp, de, dl = (x[i] for i in range(6))

    def eff(V):   # thrust voltage beyond the dead band (odd)
        return ca.sign(V) * ca.fmax(ca.fabs(V) - P["V_dz"], 0)
    vf, vb = eff(u[0]), eff(u[1])
    vs, vd = vf + vb, vf - vb
    L1 = P["l_p"] * P["K_f"]
    L2 = P["g"] * (P["m_c"] * P["l_c"] - 2 * P["m_p"] * P["l_h"])
    L3 = P["l_h"] * P["K_f"]
    L4 = -P["l_h"] * P["K_f"]
    ddp = (L1 * vd - P["B_p"] * dp) / P["J_p"]
    dde = (L2 * ca.cos(el - P["e_c"]) + L3 * vs * ca.cos(pit) - P["B_e"] * de) / P["J_e"]
    ddl = (L4 * vs * ca.cos(el) * ca.sin(pit) - P["B_lambda"] * dl) / P["J_lambda"]
    return ca.Function("quanser", [x, u, p], [ca.vertcat(dp, de, dl, ddp, dde, ddl)])


@lru_cache(maxsize=8)
def encoder_model(which: tuple[str, ...] = OUTPUTS):
    """The model as the encoders see it, for a fit of its initial state: CasADi Functions
    f(x, u, q) -> x' and h(x, u, q) -> the encoders ``which`` of (pitch, elev, travel), of
    the parameters q = PARAMS + (e_offset,) — :func:`dynamics` with the elevation read from
    the table."""
    import casadi as ca

    x, u, q = ca.SX.sym("x", 6), ca.SX.sym("u", 2), ca.SX.sym("q", len(PARAMS) + 1)
    f = ca.Function("quanser_ode", [x, u, q], [dynamics()(x, u, q[:len(PARAMS)])])
    y = {"pitch": x[0], "elev": x[1] - q[len(PARAMS)], "travel": x[2]}
    h = ca.Function("quanser_encoders", [x, u, q], [ca.vertcat(*[y[n] for n in which])])
    return f, h


@lru_cache(maxsize=8)
def step(dt: float, substeps: int = 2):
    from heli_id.models.integrate import rk4

    return rk4(dynamics(), 6, 2, len(PARAMS), dt, substeps, name="quanser_rk4")


def linearize(v: Mapping[str, float]) -> dict[str, object]:
    """Exact Jacobians at p = e = 0, Vd = 0, Vs = Vs0 (no dead band in the linear form)."""
    import casadi as ca

    vals = complete(v)
    gk = gains(vals)
    x0 = np.zeros(6)
    u0 = np.array([gk["V_s0"] / 2 + vals["V_dz"], gk["V_s0"] / 2 + vals["V_dz"]])
    xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    f = dynamics()(xs, us, param_vector(vals))
    A = np.array(ca.Function("A", [xs, us], [ca.jacobian(f, xs)])(x0, u0))
    B = np.array(ca.Function("B", [xs, us], [ca.jacobian(f, us)])(x0, u0))
    # K form: p'' = K1·Vd, e'' = K2·Vs, λ'' = K3·p  (∂/∂Vd = (∂/∂Vf − ∂/∂Vb)/2, ∂/∂Vs = sum/2)
    K1 = float((B[3, 0] - B[3, 1]) / 2)
    K2 = float((B[4, 0] + B[4, 1]) / 2)
    K3 = float(A[5, 0])
    return {"A": A, "B": B, "K1": K1, "K2": K2, "K3": K3, "V_s0": gk["V_s0"], "u0": u0}
