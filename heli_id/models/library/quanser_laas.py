"""The LAAS 3-DOF helicopter benchmark structure (models-and-linear.md), as the CTU lab
identified it with MATLAB nlgreyest: inputs Fs = f1 + f2 and Fd = f1 − f2 (the rotors'
dimensionless scaled forces), outputs the three encoder angles.

    travel'' = −cl·travel' − bl·cos(elev)·sin(pitch)·Fs
    elev''   = −ae1·sin(elev) − ae2·sin(elev)·cos(pitch) − ce·elev' + be·cos(pitch)·Fs
    pitch''  = −at·cos(elev)·sin(pitch) − ct·pitch' + bt·Fd

The start values are the lab's (a poor start: several parameters at 0); the three dampings
cl, ce, ct are kept non-negative (a negative one would feed energy in: no rig does that).
"""

import casadi as ca

RIG_KIND = "quanser"
STATES = ["travel", "dtravel", "elev", "delev", "pitch", "dpitch"]
STATE_UNITS = ["rad", "rad/s", "rad", "rad/s", "rad", "rad/s"]
INPUTS = ["Fs", "Fd"]
OUTPUTS = ["travel", "elev", "pitch"]
PARAMETERS = {
    "cl": {"value": 0.0, "lower": 0.0, "unit": "1/s"},
    "bl": {"value": 0.0, "unit": "1/s^2"},
    "ae1": {"value": 1.131, "unit": "1/s^2"},
    "ae2": {"value": 0.0361, "unit": "1/s^2"},
    "ce": {"value": 0.0829, "lower": 0.0, "unit": "1/s"},
    "be": {"value": 0.0, "unit": "1/s^2"},
    "at": {"value": -0.331, "unit": "1/s^2"},
    "ct": {"value": 0.0, "lower": 0.0, "unit": "1/s"},
    "bt": {"value": 0.0, "unit": "1/s^2"},
}


def ode(x, u, p):
    travel, dtravel, elev, delev, pitch, dpitch = (x[i] for i in range(6))
    Fs, Fd = u[0], u[1]
    ddtravel = -p["cl"] * dtravel - p["bl"] * ca.cos(elev) * ca.sin(pitch) * Fs
    ddelev = (-p["ae1"] * ca.sin(elev) - p["ae2"] * ca.sin(elev) * ca.cos(pitch)
              - p["ce"] * delev + p["be"] * ca.cos(pitch) * Fs)
    ddpitch = -p["at"] * ca.cos(elev) * ca.sin(pitch) - p["ct"] * dpitch + p["bt"] * Fd
    return ca.vertcat(dtravel, ddtravel, delev, ddelev, dpitch, ddpitch)
