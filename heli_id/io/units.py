"""Units: conversion of bracketed column units to the canonical unit of each signal.

A column ``elev [deg]`` is converted to radians, ``t [ms]`` to seconds, ``delta_m [g]`` to
kilograms. A unit this table does not know is an error, never a guess; a unit of the wrong
dimension for a known signal (``t [mm]``) is an error too.
"""

from __future__ import annotations

import math
import re

from heli_id.constants import KGF

# unit -> (dimension, factor to the canonical unit of that dimension)
UNITS: dict[str, tuple[str, float]] = {
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "us": ("time", 1e-6),
    "min": ("time", 60.0),
    "rad": ("angle", 1.0),
    "deg": ("angle", math.pi / 180.0),
    "°": ("angle", math.pi / 180.0),
    "rev": ("angle", 2.0 * math.pi),
    "rad/s": ("angular_rate", 1.0),
    "deg/s": ("angular_rate", math.pi / 180.0),
    "rpm": ("angular_rate", 2.0 * math.pi / 60.0),
    "kg": ("mass", 1.0),
    "g": ("mass", 1e-3),
    "m": ("length", 1.0),
    "cm": ("length", 1e-2),
    "mm": ("length", 1e-3),
    "MU": ("machine_unit", 1.0),
    "%": ("percent", 1.0),
    "V": ("voltage", 1.0),
    "mV": ("voltage", 1e-3),
    "N": ("force", 1.0),
    "mN": ("force", 1e-3),
    "kgf": ("force", KGF),
    "gf": ("force", KGF * 1e-3),
    "N*m": ("torque", 1.0),
    "N·m": ("torque", 1.0),
    "Nm": ("torque", 1.0),
    "m/s^2": ("acceleration", 1.0),
    "m/s²": ("acceleration", 1.0),
    "kg*m^2": ("inertia", 1.0),
    "kg·m²": ("inertia", 1.0),
    "kg*m2": ("inertia", 1.0),
    "g*mm^2": ("inertia", 1e-9),
    "g·mm²": ("inertia", 1e-9),
    "m/s2": ("acceleration", 1.0),
    "Hz": ("frequency", 1.0),          # the FRF tables of fit frf
    "dB": ("decibel", 1.0),
    "1": ("dimensionless", 1.0),
    "-": ("dimensionless", 1.0),
}

# canonical dimension of every signal and metadata key named in the interface
SIGNAL_DIMENSION: dict[str, str] = {
    "t": "time",
    "u1": "machine_unit", "u2": "machine_unit",
    "y_elev": "machine_unit", "y_azim": "machine_unit",
    # short names (y, u) carry no dimension here: a generic log's 'y [V]' is believed; the
    # CE150's own experiments check that their 'y' is in MU
    "elev": "angle", "azim": "angle", "angle": "angle", "pitch": "angle", "travel": "angle",
    "yaw": "angle", "roll": "angle",
    "theta": "angle", "alpha0": "angle", "incline": "angle",
    "delta_m": "mass", "mass": "mass", "m_c": "mass", "m_p": "mass",
    "l0": "length", "L": "length", "d": "length", "l_c": "length", "l_h": "length", "l_p": "length",
    "g": "acceleration",
    "v_f": "voltage", "v_b": "voltage",
    "gyro_x": "angular_rate", "gyro_y": "angular_rate", "gyro_z": "angular_rate",
    "acc_x": "acceleration", "acc_y": "acceleration", "acc_z": "acceleration",
    "pwm": "percent", "thrust": "force", "F1": "force", "F2": "force",
    "I_L": "inertia", "I_x": "inertia", "I_y": "inertia",
}

CANONICAL = {"time": "s", "angle": "rad", "angular_rate": "rad/s", "mass": "kg",
             "length": "m", "machine_unit": "MU", "percent": "%", "voltage": "V",
             "force": "N", "torque": "N*m", "acceleration": "m/s^2", "inertia": "kg*m^2",
             "frequency": "Hz", "decibel": "dB", "dimensionless": "1"}


def canonical_unit(name: str, stated: str | None = None) -> str:
    """The unit a signal's values are in after loading: its interface dimension's canonical
    unit, else that of the unit its file stated, else '1'."""
    dim = SIGNAL_DIMENSION.get(name) or (UNITS[stated][0] if stated in UNITS else None)
    return CANONICAL.get(dim, "1") if dim else "1"


_NAME_UNIT = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(\[\s*(?P<unit>[^\[\]]*?)\s*\])?\s*$")


def split_name_unit(text: str) -> tuple[str, str | None]:
    """``"elev [deg]"`` -> ``("elev", "deg")``; ``"t"`` -> ``("t", None)``.

    Raises ``ValueError`` with a short reason when the text is not of that form.
    """
    m = _NAME_UNIT.match(text)
    if m is None or not m.group("name"):
        raise ValueError(f"cannot read a name and unit from {text!r}")
    return m.group("name"), m.group("unit")


def factor(name: str, unit: str | None) -> float:
    """Factor that converts values of signal ``name`` given in ``unit`` to canonical units.

    Raises ``ValueError`` for an unknown unit or one of the wrong dimension.
    """
    if unit is None or unit == "":
        return 1.0
    if unit not in UNITS:
        raise ValueError(f"unknown unit [{unit}] (known: {', '.join(sorted(UNITS))})")
    dim, f = UNITS[unit]
    expected = SIGNAL_DIMENSION.get(name)
    if expected is not None and dim != expected:
        raise ValueError(f"unit [{unit}] is a {dim.replace('_', ' ')}, but {name} is a "
                         f"{expected.replace('_', ' ')}")
    return f


# What the rigs can physically show, in canonical units: a value outside is a unit mistake
# (degrees read as radians, milliseconds as seconds, grams as kilograms) far more often than
# a measurement. name -> (largest magnitude, unit, the likely mistake and its fix)
PLAUSIBLE: dict[str, tuple[float, str, str]] = {
    "elev": (2.0, "rad", "degrees? name it 'elev [deg]'"),
    "pitch": (2.0, "rad", "degrees? name it 'pitch [deg]'"),
    "theta": (3.2, "rad", "degrees? name it 'theta [deg]'"),
    "alpha0": (6.3, "rad", "degrees? write 'alpha0 [deg]'"),
    "elev_rest": (2.0, "rad", "degrees? write 'elev_rest [deg]'"),
    "incline": (3.2, "rad", "degrees? write 'incline [deg]'"),
    "u1": (2.0, "MU", "percent? the CE150 commands are in MU, ±1"),
    "u2": (2.0, "MU", "percent? the CE150 commands are in MU, ±1"),
    "delta_m": (1.0, "kg", "grams? write 'delta_m [g]'"),
    "l0": (1.0, "m", "millimetres? write 'l0 [mm]'"),
    "l_c": (3.0, "m", "millimetres? write 'l_c [mm]'"),
    "l_h": (3.0, "m", "millimetres? write 'l_h [mm]'"),
    "l_p": (3.0, "m", "millimetres? write 'l_p [mm]'"),
    "L": (5.0, "m", "millimetres? write 'L [mm]'"),
    "d": (5.0, "m", "millimetres? write 'd [mm]'"),
    "m_c": (20.0, "kg", "grams? write 'm_c [g]'"),
    "m_p": (20.0, "kg", "grams? write 'm_p [g]'"),
    "mass": (100.0, "kg", "grams? write 'mass [g]'"),
    "pwm": (100.0, "%", "a duty cycle lies between 0 and 100 %"),
}
GRAVITY_RANGE = (9.7, 9.9)       # m/s², anywhere a lab stands


def implausible(name: str, values) -> str | None:
    """Why values of signal or metadata ``name`` cannot be what they claim, or None."""
    import numpy as np

    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    if name == "g":
        lo, hi = GRAVITY_RANGE
        if v.min() < lo or v.max() > hi:
            return (f"g = {v.min():g} m/s² is not the local gravity ({lo}–{hi} m/s²): give it "
                    "in m/s²")
        return None
    if name not in PLAUSIBLE:
        return None
    top, unit, hint = PLAUSIBLE[name]
    worst = float(np.max(np.abs(v)))
    if worst > top:
        return (f"reaches {worst:g} {unit}, beyond what the rigs can show (±{top:g} {unit}): "
                f"{hint}")
    return None
