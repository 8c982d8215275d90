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
    # Quanser 3-DOF helicopter
    "encoder-offset": ("heli_id.experiments.encoder_offset:EncoderOffset",
                       "Quanser resting attitude (encoder zero) e_offset"),
    "hover": ("heli_id.experiments.hover:Hover",
              "Quanser hover voltage V_s0, K_f and the point-mass gains"),
    "elevation-static": ("heli_id.experiments.elevation_static:ElevationStatic",
                         "Quanser static elevation vs voltage, models by AIC"),
    "elevation-dynamics": ("heli_id.experiments.elevation_dynamics:ElevationDynamics",
                           "Quanser elevation oscillation per voltage, Je/|L2|, J_e"),
    "flight-dynamics": ("heli_id.experiments.flight_dynamics:FlightDynamics",
                        "Quanser K1, K2, K3 fitted to logged flight"),
    "imu-noise": ("heli_id.experiments.imu_noise:ImuNoise",
                  "Quanser IMU measurement covariance R_d, spectra, gyro biases"),
    "kalman-tune": ("heli_id.experiments.kalman_tune:KalmanTune",
                    "Quanser Kalman filter process noise Q_d tuned against the encoders"),
    # twin rotor
    "center-of-mass": ("heli_id.experiments.center_of_mass:CenterOfMass",
                       "twin rotor: centre of mass and weight from two load cells"),
    "pendulum-inertia": ("heli_id.experiments.pendulum_inertia:PendulumInertia",
                         "twin rotor: inertia from a pendulum swing"),
    "principal-inertia": ("heli_id.experiments.principal_inertia:PrincipalInertia",
                          "twin rotor: product of inertia and principal axes (Mohr circle)"),
    "thrust-curve": ("heli_id.experiments.thrust_curve:ThrustCurve",
                     "twin rotor: thrust against PWM duty (models compared by AICc)"),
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
