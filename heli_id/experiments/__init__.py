"""The experiments, one module each, grouped by rig, registered by name.

The registry is the one place where an experiment's command name, its rig and its one-line
summary are declared; the class it points to carries the same name and rig (a test checks
that every entry loads and agrees). Listing the experiments (``heli-id fit --help``) imports
nothing numerical.

Layout: ``ce150/``, ``quanser/``, ``twin_rotor/`` hold each rig's experiments and their own
shared helpers (``common.py``); ``generic/`` holds the experiments that fit any rig (rig
``None``). An experiment module imports no other rig's experiments: what rigs share lives in
:mod:`heli_id.fitting` (numbers) and :mod:`heli_id.report` (figures).
"""

from __future__ import annotations

import importlib
from functools import lru_cache
from typing import NamedTuple


class Entry(NamedTuple):
    target: str               # "module:Class"
    rig: str | None           # rig kind, None for experiments on any rig
    summary: str              # one line for `heli-id fit --help`


RIGS = {"ce150": "Humusoft CE150 (2-DOF)", "quanser": "Quanser 3-DOF helicopter",
        "twin-rotor": "twin rotor (3-DOF)", None: "any rig"}

_CE = "heli_id.experiments.ce150."
_QU = "heli_id.experiments.quanser."
_TW = "heli_id.experiments.twin_rotor."
_GE = "heli_id.experiments.generic."

REGISTRY: dict[str, Entry] = {
    "sensor-calibration": Entry(_CE + "sensor_calibration:SensorCalibration", "ce150",
                                "encoder gains and offsets (k_elev, y_elev0, k_azim, y_azim0)"),
    "gravity-torque": Entry(_CE + "gravity_torque:GravityTorque", "ce150",
                            "gravity torque tau_g (or tau_gext, --axis azim) from extra masses"),
    "motor-static": Entry(_CE + "motor_static:MotorStatic", "ce150",
                          "propeller static curve a1, b1 (or kappa1, s1; --motor side)"),
    "body-dynamics": Entry(_CE + "body_dynamics:BodyDynamics", "ce150",
                           "inertia and damping I_elev, B_elev (--axis azim) from a release"),
    "motor-dynamics": Entry(_CE + "motor_dynamics:MotorDynamics", "ce150",
                            "motor time constant T1 and lag order (--motor side: T2)"),
    "cross-coupling": Entry(_CE + "cross_coupling:CrossCoupling", "ce150",
                            "reaction torque lead-lag K_r, T0r, Tpr on the inclined azimuth"),
    "gyro-gain": Entry(_CE + "gyro_gain:GyroGain", "ce150",
                       "gyroscopic gain K_gyro from hand-turned azimuth"),
    "encoder-offset": Entry(_QU + "encoder_offset:EncoderOffset", "quanser",
                            "resting attitude (encoder zero) e_offset"),
    "hover": Entry(_QU + "hover:Hover", "quanser",
                   "hover voltage, K_f and the point-mass gains"),
    "elevation-static": Entry(_QU + "elevation_static:ElevationStatic", "quanser",
                              "static elevation vs voltage, models by AIC"),
    "elevation-dynamics": Entry(_QU + "elevation_dynamics:ElevationDynamics", "quanser",
                                "elevation oscillation per voltage, Je/|L2|, J_e"),
    "flight-dynamics": Entry(_QU + "flight_dynamics:FlightDynamics", "quanser",
                             "K1, K2, K3 fitted to logged flight"),
    "imu-noise": Entry(_QU + "imu_noise:ImuNoise", "quanser",
                       "IMU measurement covariance R_d, spectra, gyro biases"),
    "kalman-tune": Entry(_QU + "kalman_tune:KalmanTune", "quanser",
                         "Kalman filter process noise Q_d tuned against the encoders"),
    "center-of-mass": Entry(_TW + "center_of_mass:CenterOfMass", "twin-rotor",
                            "centre of mass and weight from two load cells"),
    "pendulum-inertia": Entry(_TW + "pendulum_inertia:PendulumInertia", "twin-rotor",
                              "inertia from a pendulum swing"),
    "principal-inertia": Entry(_TW + "principal_inertia:PrincipalInertia", "twin-rotor",
                               "product of inertia and principal axes (Mohr circle)"),
    "thrust-curve": Entry(_TW + "thrust_curve:ThrustCurve", "twin-rotor",
                          "thrust against PWM duty (models compared by AICc)"),
    "arx": Entry(_GE + "arx:Arx", None,
                 "ARX polynomials with order selection, validation and poles"),
    "tf": Entry(_GE + "tf:TransferFunction", None,
                "continuous-time transfer function by output error (as MATLAB tfest)"),
    "ss": Entry(_GE + "ss:StateSpace", None,
                "MIMO state space: subspace start, output or prediction error (as ssest)"),
    "frf": Entry(_GE + "frf:FrequencyResponse", None,
                 "frequency response with standard errors: periodic averaging, spa, etfe"),
    "greybox": Entry(_GE + "greybox:GreyBox", None,
                     "a grey-box ODE model file fitted by output error (as MATLAB nlgreyest)"),
}


def names() -> list[str]:
    return list(REGISTRY)


def summary(name: str) -> str:
    return REGISTRY[name].summary


def by_rig() -> dict[str | None, list[str]]:
    """Experiment names grouped by rig, in the order of :data:`RIGS`."""
    out: dict[str | None, list[str]] = {r: [] for r in RIGS}
    for n, e in REGISTRY.items():
        out[e.rig].append(n)
    return {r: v for r, v in out.items() if v}


def get(name: str):
    """An instance of the experiment called ``name``."""
    from heli_id.errors import InputError, suggestion

    if name not in REGISTRY:
        raise InputError(f"unknown experiment '{name}'{suggestion(name, REGISTRY)} "
                         f"(experiments: {', '.join(REGISTRY)})")
    mod, cls = REGISTRY[name].target.split(":")
    return getattr(importlib.import_module(mod), cls)()


def variants(exp) -> list[tuple[str, dict]]:
    """The experiment's default options and each single choice that differs from them:
    ``[("", defaults), ("--motor side", {...}), ...]`` (for help texts and :func:`givers`)."""
    base = exp.resolve_options({})
    out = [("", base)]
    for o in exp.all_options():
        for c in o.choices or ():
            if c != base.get(o.name):
                out.append((f"--{o.name.replace('_', '-')} {c}", {**base, o.name: c}))
    return out


@lru_cache(maxsize=1)
def givers() -> dict[str, str]:
    """Parameter key -> the command that identifies it (``fit motor-static --motor side``),
    over every experiment and its choices; the first one wins."""
    out: dict[str, str] = {}
    for name in REGISTRY:
        exp = get(name)
        for flag, opts in variants(exp):
            for k in (p.key for p in exp.gives(opts)):
                out.setdefault(k, f"fit {name}" + (f" {flag}" if flag else ""))
    return out
