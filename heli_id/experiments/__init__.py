"""The experiments, one module each, registered by name.

The registry maps command names to ``module:Class`` so that listing the experiments (for
``heli-id fit --help``) imports nothing numerical.
"""

from __future__ import annotations

import importlib

REGISTRY: dict[str, tuple[str, str]] = {
    # name: (module:Class, one-line summary)
    "sensor-calibration": ("heli_id.experiments.sensor_calibration:SensorCalibration",
                           "CE150 encoder gains and offsets (k_elev, y_elev0, k_azim, y_azim0)"),
    "gravity-torque": ("heli_id.experiments.gravity_torque:GravityTorque",
                       "CE150 gravity torque tau_g (or tau_gext, --axis azim) from extra masses"),
    "motor-static": ("heli_id.experiments.motor_static:MotorStatic",
                     "CE150 propeller static curve a1, b1 (or kappa1, s1; --motor side)"),
    "body-dynamics": ("heli_id.experiments.body_dynamics:BodyDynamics",
                      "CE150 inertia and damping I_elev, B_elev (--axis azim) from a release"),
    "motor-dynamics": ("heli_id.experiments.motor_dynamics:MotorDynamics",
                       "CE150 motor time constant T1 and lag order (--motor side: T2)"),
    "cross-coupling": ("heli_id.experiments.cross_coupling:CrossCoupling",
                       "CE150 reaction torque lead-lag K_r, T0r, Tpr on the inclined azimuth"),
    "gyro-gain": ("heli_id.experiments.gyro_gain:GyroGain",
                  "CE150 gyroscopic gain K_gyro from hand-turned azimuth"),
    "arx": ("heli_id.experiments.arx:Arx",
            "ARX polynomials with order selection, validation and poles"),
}


def names() -> list[str]:
    return list(REGISTRY)


def summary(name: str) -> str:
    return REGISTRY[name][1]


def get(name: str):
    """An instance of the experiment called ``name``."""
    from heli_id.errors import InputError

    if name not in REGISTRY:
        raise InputError(f"unknown experiment '{name}' (experiments: {', '.join(REGISTRY)})")
    mod, cls = REGISTRY[name][0].split(":")
    return getattr(importlib.import_module(mod), cls)()
