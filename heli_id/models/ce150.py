"""The CE150 empirical nonlinear model (``spec/ce150.md``) as one CasADi definition.

States x = [ψ, ψ', φ, φ', m1a, m1b, m2a, m2b, r] (rad, rad/s, rad, rad/s, MU ×4, MU):
two first-order lag states per motor (order n ∈ {0, 1, 2} selects how many are chained into
the delayed command u_d) and the state r of the reaction-torque lead-lag. Inputs u = [u1, u2]
(MU). Parameters: :data:`PARAMS`, in that order.

    m_a' = (u − m_a)/T,  m_b' = (m_a − m_b)/T;      u_d = u (n=0), m_a (n=1), m_b (n=2)
    τi = a_i·u_d|u_d| + b_i·u_d
    r' = (u1 − r)/Tpr,   τr = Kr·(T0r/Tpr·u1 + (1 − T0r/Tpr)·r)   [= Kr(T0r s+1)/(Tpr s+1)·u1]
    I·ψ'' = τ1 − Bψ·ψ' − τg·sin ψ − Kgyro·φ'·u1·cos ψ
    Iφ·φ'' = τ2 − Bφ·φ' − τr − τgext·sin φ
    y_elev = kψ·ψ + yψ0,   y_azim = kφ·φ + yφ0

Configurations (:class:`Config`) cover the identification set-ups: azimuth fixed (elevation
experiments), elevation fixed with the azimuth axis inclined (τgext), or the free standard
position (τgext = 0). A fixed axis keeps its angle and has zero rate.
Simulation is a fixed-step RK4 with the measured input held over each sample (the input
enters the integrator as a parameter), compiled once per configuration and step.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping

import numpy as np

STATES = ("elev", "elev_rate", "azim", "azim_rate", "m1a", "m1b", "m2a", "m2b", "r")
STATE_UNITS = ("rad", "rad/s", "rad", "rad/s", "MU", "MU", "MU", "MU", "MU")
INPUTS = ("u1", "u2")
OUTPUTS = ("y_elev", "y_azim")
PARAMS = ("k_elev", "y_elev0", "k_azim", "y_azim0", "tau_g", "tau_gext", "a1", "b1", "a2",
          "b2", "I_elev", "B_elev", "I_azim", "B_azim", "T1", "T2", "K_r", "T0r", "Tpr",
          "K_gyro")
UNITS = {"k_elev": "MU/rad", "y_elev0": "MU", "k_azim": "MU/rad", "y_azim0": "MU",
         "tau_g": "N*m", "tau_gext": "N*m", "a1": "N*m/MU^2", "b1": "N*m/MU",
         "a2": "N*m/MU^2", "b2": "N*m/MU", "kappa1": "N*m/MU", "s1": "MU", "kappa2": "N*m/MU",
         "s2": "MU", "I_elev": "kg*m^2", "B_elev": "N*m*s", "I_azim": "kg*m^2",
         "B_azim": "N*m*s", "T1": "s", "n1": "1", "T2": "s", "n2": "1", "K_r": "N*m/MU",
         "T0r": "s", "Tpr": "s", "K_gyro": "N*m*s/(rad*MU)"}
# typical values of the manual (chapter 3); every real rig differs
TYPICAL = {"k_elev": 1 / np.pi, "y_elev0": -0.5, "k_azim": 1 / np.pi, "y_azim0": 0.0,
           "tau_g": 3.83e-2, "tau_gext": 0.0, "a1": 0.105, "b1": 0.00936, "a2": 0.033,
           "b2": 0.0294, "I_elev": 4.37e-3, "B_elev": 1.84e-3, "I_azim": 4.14e-3,
           "B_azim": 8.69e-3, "T1": 0.3, "T2": 0.25, "K_r": 1.62e-3, "T0r": 2.7,
           "Tpr": 0.75, "K_gyro": 0.015}


@dataclass(frozen=True)
class Config:
    n1: int = 2
    n2: int = 2
    fix_elev: bool = False
    fix_azim: bool = False
    inclined: bool = False       # azimuth axis inclined: τgext acts

    def __post_init__(self):
        if self.n1 not in (0, 1, 2) or self.n2 not in (0, 1, 2):
            raise ValueError("motor lag orders must be 0, 1 or 2")


STANDARD = Config()
AZIMUTH_FIXED = Config(fix_azim=True)
ELEVATION_FIXED_INCLINED = Config(fix_elev=True, inclined=True)


def param_vector(values: Mapping[str, float]) -> np.ndarray:
    """Parameters in :data:`PARAMS` order (missing ones from the manual's typical values,
    which only matter where the configuration uses them)."""
    return np.array([float(values.get(k, TYPICAL[k])) for k in PARAMS])


def _lag(ca, u, xa, xb, T, n):
    if n == 0:
        return u, 0 * xa, 0 * xb
    da = (u - xa) / T
    db = (xa - xb) / T
    return (xa if n == 1 else xb), da, (db if n == 2 else 0 * xb)


@lru_cache(maxsize=32)
def dynamics(config: Config = STANDARD):
    """CasADi Function f(x[9], u[2], p[20]) -> (x' [9], y [2])."""
    import casadi as ca

    x = ca.SX.sym("x", len(STATES))
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAMS))
    P = {k: p[i] for i, k in enumerate(PARAMS)}
    psi, dpsi, phi, dphi, m1a, m1b, m2a, m2b, r = (x[i] for i in range(9))
    u1, u2 = u[0], u[1]
    u1d, d1a, d1b = _lag(ca, u1, m1a, m1b, P["T1"], config.n1)
    u2d, d2a, d2b = _lag(ca, u2, m2a, m2b, P["T2"], config.n2)
    tau1 = P["a1"] * u1d * ca.fabs(u1d) + P["b1"] * u1d
    tau2 = P["a2"] * u2d * ca.fabs(u2d) + P["b2"] * u2d
    dr = (u1 - r) / P["Tpr"]
    tau_r = P["K_r"] * (P["T0r"] / P["Tpr"] * u1 + (1 - P["T0r"] / P["Tpr"]) * r)
    rate_phi = 0 if config.fix_azim else dphi
    ddpsi = (tau1 - P["B_elev"] * dpsi - P["tau_g"] * ca.sin(psi)
             - P["K_gyro"] * rate_phi * u1 * ca.cos(psi)) / P["I_elev"]
    gext = P["tau_gext"] * ca.sin(phi) if config.inclined else 0
    ddphi = (tau2 - P["B_azim"] * dphi - tau_r - gext) / P["I_azim"]
    if config.fix_elev:
        dpsi_out, ddpsi = 0 * dpsi, 0 * ddpsi
    else:
        dpsi_out = dpsi
    if config.fix_azim:
        dphi_out, ddphi = 0 * dphi, 0 * ddphi
    else:
        dphi_out = dphi
    xdot = ca.vertcat(dpsi_out, ddpsi, dphi_out, ddphi, d1a, d1b, d2a, d2b, dr)
    y = ca.vertcat(P["k_elev"] * psi + P["y_elev0"], P["k_azim"] * phi + P["y_azim0"])
    return ca.Function("ce150", [x, u, p], [xdot, y], ["x", "u", "p"], ["xdot", "y"])


@lru_cache(maxsize=64)
def rk4_step(config: Config, dt: float, substeps: int = 4):
    """CasADi Function F(x, u, p) -> x after one sample time ``dt`` (input held)."""
    import casadi as ca

    f = dynamics(config)
    x = ca.SX.sym("x", len(STATES))
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAMS))
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u, p)[0]
        k2 = f(xk + h / 2 * k1, u, p)[0]
        k3 = f(xk + h / 2 * k2, u, p)[0]
        k4 = f(xk + h * k3, u, p)[0]
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("ce150_rk4", [x, u, p], [xk])


def simulate(params: Mapping[str, float], t: np.ndarray, u: np.ndarray, x0=None,
             config: Config = STANDARD, substeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """States (N×9) and outputs (N×2) at the times ``t`` (uniform), inputs ``u`` (N×2)
    held over each sample."""
    import casadi as ca

    t = np.asarray(t, float)
    u = np.atleast_2d(np.asarray(u, float))
    if u.shape[0] != t.size:
        u = u.T
    n = t.size
    dt = float(np.median(np.diff(t))) if n > 1 else 0.01
    if n > 1 and np.max(np.abs(np.diff(t) - dt)) > 1e-6 * max(dt, 1e-12) + 1e-9:
        raise ValueError("simulate needs a uniform time grid")
    p = param_vector(params)
    x0 = np.zeros(len(STATES)) if x0 is None else np.asarray(x0, float)
    F = rk4_step(config, round(dt, 12), substeps)
    sim = F.mapaccum("sim", max(n - 1, 1))
    X = np.array(sim(x0, u[:-1].T if n > 1 else u.T, ca.repmat(p, 1, max(n - 1, 1))))
    states = np.vstack([x0, X.T])[:n]
    out = dynamics(config).map(n)
    Y = np.array(out(states.T, u.T, ca.repmat(p, 1, n))[1]).T
    return states, Y
