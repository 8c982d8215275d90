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

from heli_id.io.params import Parameter, ParameterSet
from heli_id.io.records import write_csv
from heli_id.models import ce150

DT = 0.01
COUNTS_PER_REV = 4096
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


class Sensor:
    """Encoder quantisation with vibration noise; quantum in MU from the gain."""

    def __init__(self, rng, k: float, noise_counts: float = 0.6):
        self.rng = rng
        self.q = 2 * math.pi * k / COUNTS_PER_REV
        self.noise = noise_counts * self.q

    def __call__(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, float) + self.noise * self.rng.standard_normal(np.shape(y))
        return np.round(y / self.q) * self.q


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
    M = dms * 9.81 * l0s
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
        p["tau_g"] = truth["tau_g"] + dm * 9.81 * l0
        p["I_elev"] = truth["I_elev"] + dm * l0 ** 2
        U = np.column_stack([u, np.zeros_like(u)])
        X, Y = ce150.simulate(p, t, U, config=ce150.AZIMUTH_FIXED)
        y = Sensor(rng, truth["k_elev"])(Y[:, 0])
        return {"t": t, "u1": u, "y_elev": y}
    p["tau_gext"] = truth["tau_gext"] + dm * 9.81 * l0
    p["I_azim"] = truth["I_azim"] + dm * l0 ** 2
    p["K_r"] = 0.0                         # main motor off
    U = np.column_stack([np.zeros_like(u), u])
    X, Y = ce150.simulate(p, t, U, config=ce150.ELEVATION_FIXED_INCLINED)
    y = Sensor(rng, truth["k_azim"])(Y[:, 1])
    return {"t": t, "u2": u, "y_azim": y}


def truth_set(truth, rig_id: str) -> ParameterSet:
    params = {k: Parameter(v, ce150.UNITS[k], None, "virtual-rig") for k, v in truth.items()}
    return ParameterSet(params, {}, rig_id, "ce150",
                        [{"experiment": "virtual-rig", "options": {"note": "truth of the "
                          "simulated rig; n1 = n2 = 2 lags; encoders 4096 counts/rev; "
                          "dt = 0.01 s"}}])


def generate(out: str | os.PathLike, seed: int = 1, rig_id: str | None = None) -> dict[str, str]:
    """Write every log of this issue's experiments and ``truth.toml`` into ``out``."""
    out = os.fspath(out)
    os.makedirs(out, exist_ok=True)
    rig_id = rig_id or f"ce150-seed{seed}"
    truth = draw_truth(seed)
    rng = np.random.default_rng(seed + 1000)
    files = {}
    meta = {"rig": rig_id, "source": f"heli-id virtual CE150, seed {seed}"}

    def put(name, cols, extra=None, precision=9):
        path = os.path.join(out, name)
        write_csv(path, cols, {**meta, **(extra or {})}, precision)
        files[name] = path

    put("calibration.csv", calibration(truth, rng),
        {"experiment": "sensor-calibration: body held at protractor angles / full turns"})
    put("gravity_torque.csv", gravity_trials(truth, rng, "elev"),
        {"experiment": "gravity-torque: motors off, extra mass along the beam", "alpha0": math.pi / 2})
    put("gravity_torque_azim.csv", gravity_trials(truth, rng, "azim"),
        {"experiment": "gravity-torque --axis azim: azimuth axis inclined", "incline": math.pi / 2,
         "alpha0": math.pi / 2})
    # small steps, as a lab does it: a large step swings the lightly damped body for minutes
    main_levels = [0.0, -0.1, -0.2, -0.3, -0.4, -0.2, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7,
                   0.8, 0.9, 1.0]
    put("motor_static.csv", motor_staircase(truth, rng, "main", 0.1, 0.1, main_levels, 28.0),
        {"experiment": "motor-static: azimuth fixed, u1 staircase", "delta_m": 0.1, "l0": 0.1},
        precision=7)
    side_levels = [0.0, -0.3, -0.6, -0.3, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    put("motor_static_side.csv", motor_staircase(truth, rng, "side", 0.05, 0.1, side_levels,
                                                 15.0),
        {"experiment": "motor-static --motor side: azimuth inclined, u2 staircase",
         "delta_m": 0.05, "l0": 0.1, "incline": math.pi / 2}, precision=7)
    tpath = os.path.join(out, "truth.toml")
    truth_set(truth, rig_id).write(tpath)
    files["truth.toml"] = tpath
    return files
