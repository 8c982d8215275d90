"""Virtual CE150: a rig drawn around the manual's typical values, and the logs of its
identification experiments, simulated from :mod:`heli_id.models.ce150` in each set-up.

Measurement model: incremental encoders (4096 counts per revolution: with kψ = 1/π MU/rad a
quantum of 2/4096 MU ≈ 0.088°), plus body vibration noise before quantisation; commands
saturated to ±1 MU; sample time 0.01 s. The truth is written beside the logs as a parameter
file (experiment ``virtual-rig``), so every generated dataset can be checked against it.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from heli_id.constants import GRAVITY

from heli_id.io.params import Parameter, ParameterSet
from heli_id.virtual import Folder
from heli_id.models import ce150
from heli_id.models.sensors import COUNTS_PER_REV, Sensor  # noqa: F401 (re-exported)

DT = 0.01
# relative spread of a real rig about the typical values (uniform ±)
SPREAD = {"k_elev": 0.02, "y_elev0": 0.05, "k_azim": 0.02, "tau_g": 0.12, "a1": 0.15,
          "b1": 0.25, "a2": 0.15, "b2": 0.2, "I_elev": 0.1, "B_elev": 0.2, "I_azim": 0.1,
          "B_azim": 0.2, "T1": 0.15, "T2": 0.15, "K_r": 0.2, "T0r": 0.15, "Tpr": 0.15,
          "K_gyro": 0.2}
TAU_GEXT_TYPICAL = 2.5e-2   # inclined azimuth: not given by the manual


def draw_truth(seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    truth = {}
    for k, v in ce150.TYPICAL.items():
        s = SPREAD.get(k, 0.0)
        truth[k] = float(v * (1 + s * (2 * rng.random() - 1)))
    truth["tau_gext"] = float(TAU_GEXT_TYPICAL * (1 + 0.15 * (2 * rng.random() - 1)))
    truth["y_azim0"] = 0.0
    return truth


def staircase(levels, hold: float, dt: float = DT):
    n = int(round(hold / dt))
    u = np.repeat(np.asarray(levels, float), n)
    t = np.arange(u.size) * dt
    return t, np.clip(u, -1, 1)


def calibration(truth, rng) -> dict[str, Any]:
    elev_deg = np.arange(-30, 61, 10.0)
    azim_deg = np.array([-360, -270, -180, -90, 0, 90, 180, 270, 360], float)
    se, sa = Sensor(rng, truth["k_elev"]), Sensor(rng, truth["k_azim"])
    # each held point is the mean of 2 s of samples
    ye = [se(truth["k_elev"] * math.radians(a) + truth["y_elev0"] + np.zeros(200)).mean()
          for a in elev_deg]
    ya = [sa(truth["k_azim"] * math.radians(a) + truth["y_azim0"] + np.zeros(200)).mean()
          for a in azim_deg]
    return {"axis": ["elev"] * elev_deg.size + ["azim"] * azim_deg.size,
            "angle [deg]": np.r_[elev_deg, azim_deg], "y": np.r_[ye, ya]}


def gravity_trials(truth, rng, axis: str) -> dict[str, Any]:
    dms = np.array([0.005, 0.01, 0.02, 0.03, 0.005, 0.01, 0.02, 0.03])
    l0s = np.array([0.10, 0.10, 0.10, 0.10, 0.15, 0.15, 0.15, 0.15])
    tau = truth["tau_g"] if axis == "elev" else truth["tau_gext"]
    M = dms * GRAVITY * l0s
    psi = np.arctan2(M, tau)              # alpha0 = pi/2, incline = pi/2
    k, y0 = truth[f"k_{axis}"], truth[f"y_{axis}0"]
    sens = Sensor(rng, k)
    y = [sens(k * p + y0 + np.zeros(300)).mean() for p in psi]
    return {"delta_m [g]": dms * 1e3, "l0 [mm]": l0s * 1e3, f"y_{axis}": np.array(y)}


def motor_staircase(truth, rng, motor: str, dm: float, l0: float, levels, hold: float):
    """Staircase of u1 (azimuth fixed) or u2 (elevation fixed, inclined azimuth)."""
    t, u = staircase(levels, hold)
    p = dict(truth)
    if motor == "main":
        p["tau_g"] = truth["tau_g"] + dm * GRAVITY * l0
        p["I_elev"] = truth["I_elev"] + dm * l0 ** 2
        U = np.column_stack([u, np.zeros_like(u)])
        X, Y = ce150.simulate(p, t, U, config=ce150.AZIMUTH_FIXED)
        y = Sensor(rng, truth["k_elev"])(Y[:, 0])
        return {"t": t, "u1": u, "y_elev": y}
    p["tau_gext"] = truth["tau_gext"] + dm * GRAVITY * l0
    p["I_azim"] = truth["I_azim"] + dm * l0 ** 2
    p["K_r"] = 0.0                         # main motor off
    U = np.column_stack([np.zeros_like(u), u])
    X, Y = ce150.simulate(p, t, U, config=ce150.ELEVATION_FIXED_INCLINED)
    y = Sensor(rng, truth["k_azim"])(Y[:, 1])
    return {"t": t, "u2": u, "y_azim": y}


def _release(truth, rng, axis: str, level: float, offset: float, duration: float,
             B: float):
    """Body displaced by ``offset`` from the settled angle at constant input, then released."""
    p = dict(truth)
    t = np.arange(int(round(duration / DT))) * DT
    if axis == "elev":
        p["B_elev"] = B
        psi_bar = math.asin((truth["a1"] * level * abs(level) + truth["b1"] * level) / truth["tau_g"])
        x0 = ce150.state(elev=psi_bar + offset, u1=level)
        U = np.column_stack([np.full(t.size, level), np.zeros(t.size)])
        X, Y = ce150.simulate(p, t, U, x0=x0, config=ce150.AZIMUTH_FIXED)
        return {"t": t, "u1": U[:, 0], "y_elev": Sensor(rng, truth["k_elev"])(Y[:, 0])}
    p["B_azim"] = B
    p["K_r"] = 0.0
    tau2 = truth["a2"] * level * abs(level) + truth["b2"] * level
    phi_bar = math.asin(tau2 / truth["tau_gext"])
    x0 = ce150.state(azim=phi_bar + offset, u2=level)
    U = np.column_stack([np.zeros(t.size), np.full(t.size, level)])
    X, Y = ce150.simulate(p, t, U, x0=x0, config=ce150.ELEVATION_FIXED_INCLINED)
    return {"t": t, "u2": U[:, 1], "y_azim": Sensor(rng, truth["k_azim"])(Y[:, 1])}


def _step(truth, rng, motor: str, before: float, after: float, t_step: float, duration: float):
    """A step of one command from a settled setpoint (the other motor off or constant)."""
    t = np.arange(int(round(duration / DT))) * DT
    u = np.where(t < t_step, before, after)
    if motor == "main":
        psi_bar = math.asin((truth["a1"] * before * abs(before) + truth["b1"] * before) / truth["tau_g"])
        x0 = ce150.state(elev=psi_bar, u1=before)
        U = np.column_stack([u, np.zeros(t.size)])
        X, Y = ce150.simulate(truth, t, U, x0=x0, config=ce150.AZIMUTH_FIXED)
        return {"t": t, "u1": u, "y_elev": Sensor(rng, truth["k_elev"])(Y[:, 0])}
    p = dict(truth, K_r=0.0)
    tau2 = truth["a2"] * before * abs(before) + truth["b2"] * before
    x0 = ce150.state(azim=math.asin(tau2 / truth["tau_gext"]), u2=before)
    U = np.column_stack([np.zeros(t.size), u])
    X, Y = ce150.simulate(p, t, U, x0=x0, config=ce150.ELEVATION_FIXED_INCLINED)
    return {"t": t, "u2": u, "y_azim": Sensor(rng, truth["k_azim"])(Y[:, 1])}


def _cross_coupling(truth, rng, u2: float, steps, duration: float):
    """Inclined azimuth, side motor constant, steps of u1: the reaction torque moves φ."""
    t = np.arange(int(round(duration / DT))) * DT
    u1 = np.zeros(t.size)
    for t0, level in steps:
        u1[t >= t0] = level
    tau2 = truth["a2"] * u2 * abs(u2) + truth["b2"] * u2
    x0 = ce150.state(azim=math.asin(tau2 / truth["tau_gext"]), u2=u2)
    U = np.column_stack([u1, np.full(t.size, u2)])
    X, Y = ce150.simulate(truth, t, U, x0=x0, config=ce150.ELEVATION_FIXED_INCLINED)
    return {"t": t, "u1": u1, "u2": U[:, 1], "y_azim": Sensor(rng, truth["k_azim"])(Y[:, 1])}


def _bump(t, t0, t1, ramp=0.5):
    """Smooth 0→1→0 profile over [t0, t1] with raised-cosine ramps."""
    w = np.zeros_like(t)
    up = (t >= t0) & (t < t0 + ramp)
    w[up] = 0.5 - 0.5 * np.cos(np.pi * (t[up] - t0) / ramp)
    w[(t >= t0 + ramp) & (t < t1 - ramp)] = 1.0
    dn = (t >= t1 - ramp) & (t < t1)
    w[dn] = 0.5 + 0.5 * np.cos(np.pi * (t[dn] - (t1 - ramp)) / ramp)
    return w


def _gyro(truth, rng, elev: float, rate: float, duration: float):
    """Standard position, main motor constant, side motor at the azimuth equilibrium; the
    azimuth turned by hand (stop, clockwise, stop, anticlockwise …) by an external torque."""
    eq = ce150.equilibrium(truth, elev=elev)
    t = np.arange(int(round(duration / DT))) * DT
    torque = rate * truth["B_azim"]
    d = np.zeros((t.size, 2))
    cycle = 14.0
    for k in range(int(duration // cycle)):
        base = 2.0 + k * cycle
        d[:, 1] += torque * _bump(t, base, base + 5.0) - torque * _bump(t, base + 7.0, base + 12.0)
    U = np.tile(eq["u"], (t.size, 1))
    X, Y = ce150.simulate(truth, t, U, x0=eq["x"], config=ce150.STANDARD, disturbance=d)
    return {"t": t, "u1": U[:, 0], "u2": U[:, 1],
            "y_elev": Sensor(rng, truth["k_elev"])(Y[:, 0]),
            "y_azim": Sensor(rng, truth["k_azim"])(Y[:, 1])}


def _prbs_log(truth, rng, elev: float, amplitude: float, clock: float, duration: float,
              seed: int):
    """Azimuth fixed, u1 a PRBS about the equilibrium of ``elev``."""
    from heli_id.simulation.excitation import prbs

    eq = ce150.equilibrium(truth, elev=elev, config=ce150.AZIMUTH_FIXED)
    t, u1 = prbs(duration, DT, clock, amplitude, eq["u1"], seed=seed)
    U = np.column_stack([u1, np.zeros(t.size)])
    X, Y = ce150.simulate(truth, t, U, x0=eq["x"], config=ce150.AZIMUTH_FIXED)
    return {"t": t, "u1": u1, "y_elev": Sensor(rng, truth["k_elev"])(Y[:, 0])}, eq


# the PID loops of the closed-loop log (manual 5.1.3: elevation on u1, azimuth on u2)
PID_LOOPS = (("elevation", "u1", "y_elev", "w_elev", 0.15, 3.0, 1.0),
             ("azimuth", "u2", "y_azim", "w_azim", 0.5, 5.0, 0.8))


class _Measured:
    """A plant whose outputs are read through the encoders (noise, quantisation): the loop
    feeds back what a real rig's controller sees."""

    def __init__(self, plant, sensors):
        self.plant, self.sensors = plant, sensors
        self.inputs, self.outputs = plant.inputs, plant.outputs

    def start(self, u0, y0):
        return self.plant.start(u0, y0)

    def step(self, x, u):
        return self.plant.step(x, u)

    def output(self, x, u):
        y = self.plant.output(x, u)
        return np.array([s(np.array([v]))[0] for s, v in zip(self.sensors, y)])


def controller_doc(eq) -> dict:
    """The controller file (pid.toml) of the closed-loop log."""
    offsets = {"u1": eq["u1"], "u2": eq["u2"]}
    return {"loop": [{"name": n, "input": i, "output": o, "reference": r, "type": "pid", "K": K,
                      "Ti": Ti, "Td": Td, "N": 5.0, "Ts": DT, "u_min": -1.0, "u_max": 1.0,
                      "offset": float(offsets[i]), "anti_windup": "clamp"}
                     for n, i, o, r, K, Ti, Td in PID_LOOPS]}


def _closed_loop(truth, rng, duration: float = 60.0):
    """Standard position, both PID loops closed (:mod:`heli_id.simulation.control`) on encoder
    readings; elevation reference steps 0.4 ↔ 0.6 rad every 10 s, azimuth 0 ↔ 0.5 rad every
    15 s. Returns the log's columns and the controller file."""
    from heli_id.simulation.control import closed_loop, parse_loop
    from heli_id.simulation.plants import CE150Plant
    from heli_id.models.rig import RigModel

    eq = ce150.equilibrium(truth, elev=0.4)
    t = np.arange(int(round(duration / DT))) * DT
    ke, ka = truth["k_elev"], truth["k_azim"]
    w_e = np.where((t // 10) % 2 == 0, ke * 0.4, ke * 0.6) + truth["y_elev0"]
    w_a = np.where((t // 15) % 2 == 0, 0.0, ka * 0.5) + truth["y_azim0"]
    doc = controller_doc(eq)
    loops = [parse_loop("pid.toml", i, d) for i, d in enumerate(doc["loop"])]
    plant = _Measured(CE150Plant(RigModel("truth", truth, ce150.STANDARD, "standard"), DT),
                      [Sensor(rng, ke), Sensor(rng, ka)])
    sig = {"w_elev": w_e, "w_azim": w_a, "u1": np.full(t.size, eq["u1"]),
           "u2": np.full(t.size, eq["u2"]), "y_elev": np.full(t.size, w_e[0]),
           "y_azim": np.full(t.size, w_a[0])}
    out = closed_loop(plant, loops, t, sig)
    return {"t": t, "w_elev": w_e, "w_azim": w_a, "u1": out["u1"], "u2": out["u2"],
            "y_elev": out["y_elev"], "y_azim": out["y_azim"]}, doc


def truth_set(truth, rig_id: str, extra: dict | None = None) -> ParameterSet:
    params = {k: Parameter(v, ce150.UNITS[k], None, "virtual-rig") for k, v in truth.items()}
    params["n1"] = Parameter(2.0, "1", None, "virtual-rig")
    params["n2"] = Parameter(2.0, "1", None, "virtual-rig")
    return ParameterSet(params, {}, rig_id, "ce150",
                        [{"experiment": "virtual-rig", "options": {
                            "note": "truth of the simulated rig; n1 = n2 = 2 lags; encoders "
                                    "4096 counts/rev; dt = 0.01 s", **(extra or {})}}])


# body-dynamics releases: damping grows with rotor speed (manual 3.4.3)
B_SLOPE = 1.2      # B_elev(u1) = B_elev·(1 + B_SLOPE·(u1 − u1 of the middle level))
RELEASE_ELEVS = (0.3, 0.6, 0.9)


def generate(out: str | os.PathLike, seed: int = 1, rig_id: str | None = None) -> dict[str, str]:
    """Write every experiment's log and ``truth.toml`` into ``out``."""
    rig_id = rig_id or f"ce150-seed{seed}"
    truth = draw_truth(seed)
    rng = np.random.default_rng(seed + 1000)
    folder = Folder(out, {"rig": rig_id, "source": f"heli-id virtual CE150, seed {seed}"})
    put = folder.put

    put("calibration.csv", calibration(truth, rng),
        {"experiment": "sensor-calibration: body held at protractor angles / full turns"}, 9)
    put("gravity_torque.csv", gravity_trials(truth, rng, "elev"),
        {"experiment": "gravity-torque: motors off, extra mass along the beam",
         "alpha0": math.pi / 2}, 9)
    put("gravity_torque_azim.csv", gravity_trials(truth, rng, "azim"),
        {"experiment": "gravity-torque --axis azim: azimuth axis inclined", "incline": math.pi / 2,
         "alpha0": math.pi / 2}, 9)
    # small steps, as a lab does it: a large step swings the lightly damped body for minutes
    main_levels = [0.0, -0.1, -0.2, -0.3, -0.4, -0.2, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7,
                   0.8, 0.9, 1.0]
    put("motor_static.csv", motor_staircase(truth, rng, "main", 0.1, 0.1, main_levels, 28.0),
        {"experiment": "motor-static: azimuth fixed, u1 staircase", "delta_m": 0.1, "l0": 0.1})
    side_levels = [0.0, -0.3, -0.6, -0.3, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    put("motor_static_side.csv", motor_staircase(truth, rng, "side", 0.05, 0.1, side_levels,
                                                 15.0),
        {"experiment": "motor-static --motor side: azimuth inclined, u2 staircase",
         "delta_m": 0.05, "l0": 0.1, "incline": math.pi / 2})
    levels = [ce150.input_for_torque(truth["a1"], truth["b1"], truth["tau_g"] * math.sin(e))
              for e in RELEASE_ELEVS]
    b_levels = {}
    for e, u in zip(RELEASE_ELEVS, levels):
        B = truth["B_elev"] * (1 + B_SLOPE * (u - levels[1]))
        b_levels[f"{u:.4f}"] = B
        put(f"body_dynamics_{int(round(e * 10)):02d}.csv",
            _release(truth, rng, "elev", u, 0.25, 40.0, B),
            {"experiment": "body-dynamics: azimuth fixed, constant u1, displaced and released"})
    put("body_dynamics_azim.csv", _release(truth, rng, "azim", 0.25, 0.3, 30.0, truth["B_azim"]),
        {"experiment": "body-dynamics --axis azim: azimuth inclined, constant u2, released",
         "incline": math.pi / 2})
    put("motor_dynamics.csv", _step(truth, rng, "main", levels[0], levels[1], 5.0, 25.0),
        {"experiment": "motor-dynamics: azimuth fixed, step in u1"})
    put("motor_dynamics_side.csv", _step(truth, rng, "side", 0.2, 0.45, 5.0, 20.0),
        {"experiment": "motor-dynamics --motor side: azimuth inclined, step in u2",
         "incline": math.pi / 2})
    put("cross_coupling.csv", _cross_coupling(truth, rng, 0.3, [(5.0, 0.8), (35.0, 0.2)], 65.0),
        {"experiment": "cross-coupling: azimuth inclined, u2 constant, steps in u1",
         "incline": math.pi / 2})
    put("gyro.csv", _gyro(truth, rng, 0.6, 1.0, 44.0),
        {"experiment": "gyro-gain: standard position, azimuth turned by hand"})
    arx, eq = _prbs_log(truth, rng, 0.6, 0.04, 0.3, 150.0, seed=seed)
    put("arx_prbs.csv", arx, {"experiment": "arx: azimuth fixed, PRBS on u1 about a setpoint",
                              "u1_setpoint": eq["u1"]})
    arx_v, _ = _prbs_log(truth, rng, 0.6, 0.04, 0.3, 60.0, seed=seed + 17)
    put("arx_prbs_validation.csv", arx_v, {"experiment": "arx validation record",
                                           "u1_setpoint": eq["u1"]})
    cl, pid = _closed_loop(truth, rng)
    put("closed_loop_pid.csv", cl, {"experiment": "validate --controller: standard position, "
                                                  "elevation and azimuth PID loops (pid.toml)"})
    import tomli_w

    from heli_id.io.atomic import write_text

    write_text(folder.path("pid.toml"), tomli_w.dumps(pid))
    folder.truth(truth_set(truth, rig_id, {"B_elev_vs_u1": b_levels,
                                           "arx_setpoint": {"elev": eq["elev"], "u1": eq["u1"]}}))
    return folder.files


# ------------------------------------------------------- records for fit ss and fit frf
def mimo_prbs(truth, rng, *, elev: float = 0.5, amplitude=(0.001, 0.01), clock=(0.4, 0.5),
              duration: float = 120.0, seed: int = 1, config=None):
    """Standard position, u1 and u2 independent PRBS about the equilibrium at ``elev`` (the
    side rotor balancing the reaction torque): a 2×2 record for ``fit ss``. ``config`` sets
    the motor lags (default the rig's: second order). Returns (columns, equilibrium)."""
    from heli_id.simulation.excitation import prbs

    config = config or ce150.STANDARD
    eq = ce150.equilibrium(truth, elev=elev, config=config)
    t, u1 = prbs(duration, DT, clock[0], amplitude[0], eq["u1"], seed=seed)
    _, u2 = prbs(duration, DT, clock[1], amplitude[1], eq["u2"], seed=seed + 101)
    U = np.column_stack([u1, u2])
    X, Y = ce150.simulate(truth, t, U, x0=eq["x"], config=config)
    return {"t": t, "u1": u1, "u2": u2, "y_elev": Sensor(rng, truth["k_elev"])(Y[:, 0]),
            "y_azim": Sensor(rng, truth["k_azim"])(Y[:, 1])}, eq


def multisine_log(truth, rng, *, elev: float = 0.5, amplitude: float = 0.015,
                  f_min: float = 0.05, f_max: float = 2.0, period: float = 20.0,
                  periods: int = 6, noise: bool = True, odd: bool = True):
    """Azimuth fixed, u1 a multisine of ``excite multisine`` (``periods`` whole periods)
    about the equilibrium at ``elev``; the metadata carry ``period`` as that command writes
    it. ``noise``: encoder noise and quantisation (else the exact output); ``odd``: odd
    harmonics only (the rig's even-order distortions then miss the excited lines)."""
    from heli_id.simulation.excitation import multisine

    eq = ce150.equilibrium(truth, elev=elev, config=ce150.AZIMUTH_FIXED)
    t, u1 = multisine(period * periods, DT, f_min, f_max, amplitude, eq["u1"], period, odd)
    U = np.column_stack([u1, np.zeros(t.size)])
    X, Y = ce150.simulate(truth, t, U, x0=eq["x"], config=ce150.AZIMUTH_FIXED)
    y = Sensor(rng, truth["k_elev"])(Y[:, 0]) if noise else Y[:, 0]
    return {"t": t, "u1": u1, "y_elev": y}, eq


def linear_truth(truth, eq, config) -> tuple[np.ndarray, ...]:
    """A, B, C, D of the rig linearised at the equilibrium, with the states the
    configuration uses (the truth a fitted linear model is checked against)."""
    A, B, C, D = ce150.linearize(truth, eq["x"], eq["u"], config)
    A, B, C, D, _ = ce150.reduce_states(A, B, C, D, config)
    if config.fix_azim:
        B, C, D = B[:, :1], C[:1], D[:1, :1]
    return A, B, C, D
