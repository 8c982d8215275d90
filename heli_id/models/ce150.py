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

An external torque input d = [d_elev, d_azim] (N·m, added to the right-hand sides) stands for
a hand on the body: the virtual rig uses it to turn the azimuth by hand; it is zero
everywhere else (linearisation, fitting).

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

from heli_id.errors import InputError

STATES = ("elev", "elev_rate", "azim", "azim_rate", "m1a", "m1b", "m2a", "m2b", "r")
STATE_UNITS = ("rad", "rad/s", "rad", "rad/s", "MU", "MU", "MU", "MU", "MU")
INPUTS = ("u1", "u2")
OUTPUTS = ("y_elev", "y_azim")
PARAMS = ("k_elev", "y_elev0", "k_azim", "y_azim0", "tau_g", "tau_gext", "a1", "b1", "a2",
          "b2", "I_elev", "B_elev", "I_azim", "B_azim", "T1", "T2", "K_r", "T0r", "Tpr",
          "K_gyro")
from heli_id.io.schema import CE150_POSITIVE as POSITIVE, CE150_UNITS as UNITS  # noqa: E402,F401
# typical values of the manual (chapter 3); every real rig differs
TYPICAL = {"k_elev": 1 / np.pi, "y_elev0": -0.5, "k_azim": 1 / np.pi, "y_azim0": 0.0,
           "tau_g": 3.83e-2, "tau_gext": 0.0, "a1": 0.105, "b1": 0.00936, "a2": 0.033,
           "b2": 0.0294, "I_elev": 4.37e-3, "B_elev": 1.84e-3, "I_azim": 4.14e-3,
           "B_azim": 8.69e-3, "T1": 0.3, "T2": 0.25, "K_r": 1.62e-3, "T0r": 2.7,
           "Tpr": 0.75, "K_gyro": 0.015}


def state(*, elev: float = 0.0, elev_rate: float = 0.0, azim: float = 0.0,
          azim_rate: float = 0.0, u1: float = 0.0, u2: float = 0.0) -> np.ndarray:
    """A state vector whose motor lags and reaction lead-lag have settled at the commands
    (m1a = m1b = r = u1, m2a = m2b = u2): a rig held at constant commands before a record."""
    return np.array([elev, elev_rate, azim, azim_rate, u1, u1, u2, u2, u1], float)


def free_states(*names: str) -> list[bool]:
    """The estimated-initial-state mask of the grey-box fits: True for the named states."""
    unknown = set(names) - set(STATES)
    if unknown:
        raise ValueError(f"unknown CE150 states {sorted(unknown)}")
    return [s in names for s in STATES]


LAG_STATES = {"u1": ("m1a", "m1b"), "u2": ("m2a", "m2b")}   # in chain order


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


def complete(values: Mapping[str, float]) -> dict[str, float]:
    """All of :data:`PARAMS`: the given values, and the manual's typical values for those not
    given. Experiments pass every parameter their set-up uses (their ``needs``); the ones
    filled here are those the set-up does not use (a fixed axis, a constant command's lag)."""
    return {**TYPICAL, **{k: v for k, v in values.items()}}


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
    """CasADi Function f(x[9], u[2], p[20], d[2]) -> (x' [9], y [2])."""
    import casadi as ca

    x = ca.SX.sym("x", len(STATES))
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAMS))
    d = ca.SX.sym("d", 2)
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
             - P["K_gyro"] * rate_phi * u1 * ca.cos(psi) + d[0]) / P["I_elev"]
    gext = P["tau_gext"] * ca.sin(phi) if config.inclined else 0
    ddphi = (tau2 - P["B_azim"] * dphi - tau_r - gext + d[1]) / P["I_azim"]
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
    return ca.Function("ce150", [x, u, p, d], [xdot, y], ["x", "u", "p", "d"], ["xdot", "y"])


UNROLLED = 16    # RK4 substeps written out in one expression; more are folded (see rk4_step)


@lru_cache(maxsize=64)
def rk4_step(config: Config, dt: float, substeps: int = 4):
    """CasADi Function F(x, u, p, d) -> x after one sample time ``dt`` (inputs held):
    the external torque d rides along with u as a held input. Past :data:`UNROLLED`
    substeps, a step of 8 substeps is repeated (a fold) over ⌈substeps/8⌉ parts of ``dt``."""
    import casadi as ca

    from heli_id.models.integrate import rk4

    f = dynamics(config)
    x = ca.SX.sym("x", len(STATES))
    ud = ca.SX.sym("ud", len(INPUTS) + 2)
    p = ca.SX.sym("p", len(PARAMS))
    g = ca.Function("f_ud", [x, ud, p], [f(x, ud[:2], p, ud[2:])[0]])
    parts = 1 if substeps <= UNROLLED else -(-substeps // 8)
    F = rk4(g, len(STATES), len(INPUTS) + 2, len(PARAMS), dt / parts,
            substeps if parts == 1 else 8, name="ce150_rk4_ud")
    u = ca.SX.sym("u", len(INPUTS))
    d = ca.SX.sym("d", 2)
    if parts == 1:
        return ca.Function("ce150_rk4", [x, u, p, d], [F(x, ca.vertcat(u, d), p)])
    xm, um, pm, dm = (ca.MX.sym(n, k) for n, k in (("x", len(STATES)), ("u", len(INPUTS)),
                                                    ("p", len(PARAMS)), ("d", 2)))
    held = F.fold(parts)(xm, ca.repmat(ca.vertcat(um, dm), 1, parts), ca.repmat(pm, 1, parts))
    return ca.Function("ce150_rk4", [xm, um, pm, dm], [held])


@lru_cache(maxsize=32)
def state_jacobian(config: Config = STANDARD):
    """CasADi Function J(x, u, p) = ∂ẋ/∂x (no external torque)."""
    import casadi as ca

    x, u, p = ca.SX.sym("x", len(STATES)), ca.SX.sym("u", len(INPUTS)), ca.SX.sym("p", len(PARAMS))
    xdot = dynamics(config)(x, u, p, ca.DM.zeros(2))[0]
    return ca.Function("ce150_jac_x", [x, u, p], [ca.jacobian(xdot, x)])


def fastest_rate(vals: Mapping[str, float], x0, u: np.ndarray,
                 config: Config = STANDARD) -> float:
    """The largest |λ| [1/s] of ∂ẋ/∂x over the start ``x0`` and the states settled at up to 64
    of the input rows ``u`` (N×2), elevation and azimuth held at ``x0``'s: the model's
    fastest dynamics, which the RK4 step must resolve (inf where ∂ẋ/∂x or λ is not finite)."""
    J, p = state_jacobian(config), param_vector(vals)
    x0 = np.zeros(len(STATES)) if x0 is None else np.asarray(x0, float)
    rows = np.asarray(u, float)[np.unique(np.linspace(0, len(u) - 1, 64).astype(int))]
    fastest = 0.0
    for ui in rows:
        for xi in (x0, state(elev=x0[0], azim=x0[2], u1=ui[0], u2=ui[1])):
            with np.errstate(all="ignore"):
                A = np.array(J(xi, ui, p))
                lam = np.linalg.eigvals(A) if np.all(np.isfinite(A)) else np.array([np.inf])
            if not np.all(np.isfinite(lam)):
                return float("inf")
            fastest = max(fastest, float(np.max(np.abs(lam))))
    return fastest


def substeps_for(vals: Mapping[str, float], t, u, x0=None, config: Config = STANDARD,
                 least: int = 4) -> float:
    """RK4 substeps per sample of ``t`` (uniform) so that h·|λ| ≤ 0.5 for the fastest
    eigenvalue λ (:func:`fastest_rate`), as the grey-box simulation picks them
    (:func:`heli_id.models.modelfile.substeps_at`), at least ``least``; inf where λ is not
    finite. The inputs stay held over each sample (zero-order hold)."""
    import math

    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    lam = fastest_rate(vals, x0, np.atleast_2d(u), config)
    return float("inf") if not math.isfinite(lam * dt) else max(least, math.ceil(lam * dt / 0.5))


def simulate(params: Mapping[str, float], t: np.ndarray, u: np.ndarray, x0=None,
             config: Config = STANDARD, substeps: int = 4,
             disturbance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """States (N×9) and outputs (N×2) at the times ``t`` (uniform), inputs ``u`` (N×2) and
    the optional external torques ``disturbance`` (N×2, N·m) held over each sample."""
    import casadi as ca

    t = np.asarray(t, float)
    u = np.atleast_2d(np.asarray(u, float))
    if u.shape[0] != t.size:
        u = u.T
    n = t.size
    dist = np.zeros((n, 2)) if disturbance is None else np.asarray(disturbance, float)
    dt = float(np.median(np.diff(t))) if n > 1 else 0.01
    if n > 1 and np.max(np.abs(np.diff(t) - dt)) > 1e-6 * max(dt, 1e-12) + 1e-9:
        raise ValueError("simulate needs a uniform time grid")
    p = param_vector(params)
    x0 = np.zeros(len(STATES)) if x0 is None else np.asarray(x0, float)
    F = rk4_step(config, round(dt, 12), substeps)
    m = max(n - 1, 1)
    sim = F.mapaccum("sim", m)
    X = np.array(sim(x0, u[:m].T, ca.repmat(p, 1, m), dist[:m].T))
    states = np.vstack([x0, X.T])[:n]
    out = dynamics(config).map(n)
    Y = np.array(out(states.T, u.T, ca.repmat(p, 1, n), dist.T)[1]).T
    return states, Y


def values_from(params) -> tuple[dict[str, float], Config]:
    """Parameter values and motor-lag configuration from a (merged) ParameterSet or mapping;
    the lag orders come from ``n1``/``n2`` when identified (default 2)."""
    vals = {k: (p.value if hasattr(p, "value") else float(p))
            for k, p in (params.parameters.items() if hasattr(params, "parameters")
                         else dict(params).items())}
    n1 = int(round(vals.get("n1", 2)))
    n2 = int(round(vals.get("n2", 2)))
    return vals, Config(n1=n1, n2=n2)


def tau_static(a: float, b: float, u):
    return a * u * np.abs(u) + b * u


def input_for_torque(a: float, b: float, tau: float) -> float:
    """Solve a·u|u| + b·u = τ for u (the static curve is odd and monotone)."""
    s = 1.0 if tau >= 0 else -1.0
    t = abs(tau)
    if a == 0:
        return s * t / b
    return s * (-b + np.sqrt(b * b + 4 * a * t)) / (2 * a)


def equilibrium(vals: Mapping[str, float], *, elev: float | None = None,
                u1: float | None = None, config: Config = STANDARD) -> dict[str, object]:
    """Steady state at a chosen elevation ψ̄ or main command ū1.

    Elevation: τ1(ū1) = τg·sin ψ̄. Standard position: the azimuth is at rest only when the
    side rotor cancels the reaction torque's steady value, τ2(ū2) = Kr·ū1 (the lead-lag has
    unit static gain); φ̄ is arbitrary (taken as 0). Raises ValueError when the setpoint is
    out of reach (|τ1| > τg, or |u| > 1 MU).
    """
    from heli_id.errors import InputError

    if (elev is None) == (u1 is None):
        raise InputError("equilibrium: give either the elevation setpoint or the main-motor "
                         "command u1, not both and not neither")
    a1, b1, tg = vals["a1"], vals["b1"], vals["tau_g"]
    if elev is not None:
        u1 = input_for_torque(a1, b1, tg * np.sin(elev))
    else:
        tau1 = float(tau_static(a1, b1, u1))
        if abs(tau1) > tg:
            raise InputError(f"equilibrium: u1 = {u1} MU gives {tau1:.4g} N*m, more than "
                             f"tau_g = {tg:.4g} N*m: the body would pass the vertical")
        elev = float(np.arcsin(tau1 / tg))
    if abs(u1) > 1 + 1e-12:
        raise InputError(f"equilibrium: elevation {elev:.4g} rad needs u1 = {u1:.4g} MU, beyond "
                         "the ±1 MU saturation")
    u2 = 0.0
    if not config.fix_azim and not config.inclined:
        u2 = input_for_torque(vals["a2"], vals["b2"], vals["K_r"] * u1)
        if abs(u2) > 1 + 1e-12:
            raise InputError(f"equilibrium: the azimuth needs u2 = {u2:.4g} MU to cancel the "
                             "reaction torque, beyond the ±1 MU saturation")
    x = state(elev=elev, u1=u1, u2=u2)
    return {"x": x, "u": np.array([u1, u2]), "elev": float(elev), "u1": float(u1),
            "u2": float(u2)}


def linearize(vals: Mapping[str, float], x: np.ndarray, u: np.ndarray,
              config: Config = STANDARD) -> tuple[np.ndarray, ...]:
    """Exact Jacobians A, B, C, D of the model at (x, u) (CasADi AD)."""
    import casadi as ca

    f = dynamics(config)
    xs = ca.SX.sym("x", len(STATES))
    us = ca.SX.sym("u", len(INPUTS))
    p = param_vector(vals)
    xdot, y = f(xs, us, p, ca.DM.zeros(2))
    J = ca.Function("J", [xs, us], [ca.jacobian(xdot, xs), ca.jacobian(xdot, us),
                                    ca.jacobian(y, xs), ca.jacobian(y, us)])
    return tuple(np.array(M) for M in J(x, u))


def reduce_states(A, B, C, D, config: Config):
    """Drop the states that the configuration does not use (unused lag states, a fixed
    axis): the linear model keeps only what moves."""
    keep = [0, 1, 2, 3]
    if config.fix_elev:
        keep = [k for k in keep if k not in (0, 1)]
    if config.fix_azim:
        keep = [k for k in keep if k not in (2, 3)]
    keep += [4, 5][: config.n1] + [6, 7][: config.n2]
    if not config.fix_azim:
        keep.append(8)
    idx = np.array(keep)
    return A[np.ix_(idx, idx)], B[idx], C[:, idx], D, [STATES[i] for i in idx]


@dataclass
class Analysis:
    """The linear model at a setpoint (``summary``: plain values for JSON and the terminal)
    and its channel transfer functions keyed by (output index, input index)."""

    summary: dict[str, object]
    channels: dict[tuple[int, int], dict]


def analyse(vals: Mapping[str, float], *, elev: float | None = None, u1: float | None = None,
            config: Config | None = None) -> Analysis:
    """Equilibrium, linear model, transfer matrix, poles, couplings and sampling rules at a
    setpoint: the content of ``heli-id model linearize`` and ``heli-id sampling``."""
    from heli_id.models import linear as lin

    config = config or Config(n1=int(round(vals.get("n1", 2))), n2=int(round(vals.get("n2", 2))))
    eq = equilibrium(vals, elev=elev, u1=u1, config=config)
    A, B, C, D = linearize(vals, eq["x"], eq["u"], config)
    A, B, C, D, states = reduce_states(A, B, C, D, config)
    with np.errstate(all="ignore"):
        try:
            tfs = {(i, j): lin.channel_tf(A, B, C, D, i, j) for i in range(2) for j in range(2)}
            why = not_finite(A, B, C, D, tfs)
        except (np.linalg.LinAlgError, ValueError):
            why = "its transfer functions overflow"
    if why:
        raise NotFinite(f"the linearisation at elev = {eq['elev']:.4g} rad is not finite "
                        f"({why})")
    transfer = {}
    sampling = {}
    for (i, j), tf in tfs.items():
        key = f"{OUTPUTS[i]}/{INPUTS[j]}"
        transfer[key] = {"num": tf["num"], "den": tf["den"],
                         "poles": lin.poles_list(tf["poles"]),
                         "zeros": lin.poles_list(tf["zeros"]),
                         "static_gain": lin.static_gain(tf)}
        sampling[key] = lin.sampling_rules(tf)
    coupling = lin.coupling_sizes(tfs, OUTPUTS, INPUTS)
    return Analysis({
        "A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(),
        "states": states, "inputs": list(INPUTS), "outputs": list(OUTPUTS),
        "setpoint": {"elev": eq["elev"], "u1": eq["u1"], "u2": eq["u2"],
                     "x": dict(zip(STATES, eq["x"].tolist()))},
        "poles": lin.poles_list(np.linalg.eigvals(A)),
        "transfer": transfer,
        "coupling": {"relative_peak": coupling,
                     "droppable": {k: bool(v < 0.1) for k, v in coupling.items()},
                     "rule": "a coupling may be dropped when its peak gain is below 10 % of "
                             "the direct channel's (manual 3.10.2)"},
        "sampling": sampling,
        "recommended_sampling": lin.recommended_ts(sampling),
    }, tfs)


class NotFinite(InputError):
    """A linearisation whose matrices, transfer functions or frequency responses leave the
    floating-point range: a parameter far out of range (an inertia of 1e-300 kg·m²)."""


def not_finite(A, B, C, D, tfs) -> str:
    """What of a linear model is not finite: A, B, C, D, a channel's transfer function, or its
    frequency response (with integrators and without) over :data:`heli_id.models.linear.W`
    ("" when everything is; numpy's overflow warnings are the caller's to silence)."""
    from heli_id.models import linear as lin

    for name, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            return f"matrix {name}"
    for (i, j), tf in tfs.items():
        if tf.get("zero"):
            continue
        parts = (tf["num"], tf["den"], tf["poles"], tf["zeros"], lin.freqresp(tf),
                 lin.freqresp(lin.rate_form(tf)[0]))
        if not all(np.all(np.isfinite(np.asarray(v, complex))) for v in parts):
            return f"{OUTPUTS[i]}/{INPUTS[j]}'s transfer function overflows"
    return ""


@lru_cache(maxsize=32)
def ode(config: Config = STANDARD):
    """ẋ = f(x, u, p) without the external torque: the form the grey-box fits use."""
    import casadi as ca

    f = dynamics(config)
    x, u, p = ca.SX.sym("x", len(STATES)), ca.SX.sym("u", len(INPUTS)), ca.SX.sym("p", len(PARAMS))
    return ca.Function("ce150_ode", [x, u, p], [f(x, u, p, ca.DM.zeros(2))[0]])


@lru_cache(maxsize=32)
def output(config: Config = STANDARD, which: tuple[int, ...] = (0, 1)):
    """y = h(x, u, p): the selected outputs (0: y_elev, 1: y_azim)."""
    import casadi as ca

    f = dynamics(config)
    x, u, p = ca.SX.sym("x", len(STATES)), ca.SX.sym("u", len(INPUTS)), ca.SX.sym("p", len(PARAMS))
    y = f(x, u, p, ca.DM.zeros(2))[1]
    return ca.Function("ce150_y", [x, u, p], [ca.vertcat(*[y[i] for i in which])])
