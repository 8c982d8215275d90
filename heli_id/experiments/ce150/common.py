"""What the CE150 experiments share: calibrated angles from raw encoder outputs, the extra-mass
torque of the static and release experiments (τg′ = τg + Δm·g·l0, written once), and the
simulated cost over the one model definition that the dynamic experiments scan for starting
values."""

from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from heli_id.constants import GRAVITY
from heli_id.errors import InputError
from heli_id.io.record import Record
from heli_id.models import ce150


class Axis(NamedTuple):
    output: int        # index of the model output (0: y_elev, 1: y_azim)
    raw: str           # raw encoder column [MU]
    gain: str          # calibration gain key
    offset: str        # calibration offset key
    angle_state: str   # model state of the angle
    rate_state: str    # model state of its rate


AXES = {"elev": Axis(0, "y_elev", "k_elev", "y_elev0", "elev", "elev_rate"),
        "azim": Axis(1, "y_azim", "k_azim", "y_azim0", "azim", "azim_rate")}
AXIS_NAMES = {"elev": "elevation", "azim": "azimuth"}
# the option that chooses the other axis, for a record of the wrong one
OTHER_AXIS = {"elev": "--axis azim", "azim": "--axis elev (the default)"}
OTHER_MOTOR = {"main": "--motor side", "side": "--motor main (the default)"}


def require_axis(rec: Record, axis: str, other_flag: str) -> None:
    """Refuse a record without the axis the options chose, saying so when it holds the other
    one (``other_flag``: the option that chooses that one, e.g. ``--axis azim``)."""
    ax = AXES[axis]
    if rec.has(axis) or rec.has(ax.raw):
        return
    other = "azim" if axis == "elev" else "elev"
    if rec.has(other) or rec.has(AXES[other].raw):
        col = other if rec.has(other) else AXES[other].raw
        raise InputError(f"{rec.label}: holds the {AXIS_NAMES[other]} ('{col}'), not the "
                         f"{AXIS_NAMES[axis]}: give {other_flag}")
    raise rec.missing([ax.raw, axis])


def gravity(rec: Record) -> float:
    """Local gravity [m/s²]: the record's metadata ``g``, else :data:`GRAVITY`."""
    return rec.meta_float("g", GRAVITY)


def extra_mass_torque(rec: Record, axis: str, *, required: bool = False,
                      lever_hint: str = "lever of the extra mass, m") -> np.ndarray:
    """The torque amplitude of an extra mass, Δm·g·l0 [N·m] per row, times sin(incline) on the
    inclined azimuth (gravity acts with g·sin(incline) there; ``incline`` defaults to π/2).
    ``delta_m`` and ``l0`` are metadata or columns; without ``delta_m`` there is no extra mass
    (zeros) unless ``required``."""
    if not required and not rec.has_meta("delta_m") and "delta_m" not in rec.columns:
        return np.zeros(rec.n)
    dm = rec.value_per_row("delta_m", hint="extra mass of this trial, kg")
    l0 = rec.value_per_row("l0", hint=lever_hint)
    factor = math.sin(rec.meta_float("incline", math.pi / 2)) if axis == "azim" else 1.0
    return dm * gravity(rec) * l0 * factor


def angle_from_record(rec: Record, axis: str, calibration: Mapping[str, float] | None):
    """Calibrated angle [rad] of ``axis`` ('elev'|'azim'): the ``elev``/``azim`` column, or
    the raw ``y_elev``/``y_azim`` through the calibration (k, y0). Returns (angle, was raw)."""
    if rec.has(axis):
        return rec.signal(axis), False
    ax = AXES[axis]
    if not rec.has(ax.raw):
        raise rec.missing([axis, ax.raw])
    if calibration is None:
        raise InputError(f"{rec.label}: column '{ax.raw}' is raw: give the sensor calibration "
                         f"({ax.gain}, {ax.offset}) with --params")
    return (rec.signal(ax.raw) - calibration[ax.offset]) / calibration[ax.gain], True


def measured_output(rec: Record, axis: str, vals: dict[str, float], needed_by: str):
    """(y [N], values with the calibration to fit in, unit of y): raw MU through k, y0, or a
    calibrated angle column fitted with k = 1, y0 = 0 (residuals in rad)."""
    ax = AXES[axis]
    v = dict(vals)
    if rec.has(ax.raw):
        for key in (ax.gain, ax.offset):
            if key not in v:
                if key == "y_azim0":
                    v[key] = 0.0
                    continue
                raise InputError(f"{needed_by} needs parameter '{key}' for the raw column "
                                 f"'{ax.raw}': give the sensor calibration with --params")
        return rec.signal(ax.raw), v, "MU"
    if rec.has(axis):
        v[ax.gain], v[ax.offset] = 1.0, 0.0
        return rec.signal(axis), v, "rad"
    raise rec.missing([ax.raw, axis])


def angle(y: np.ndarray, axis: str, v: Mapping[str, float]) -> np.ndarray:
    ax = AXES[axis]
    return (y - v[ax.offset]) / v[ax.gain]


def simulate_cost(vals, t, U, x0, config, y, which: int) -> float:
    """Sum of squared output errors of the model simulated on the record (inf if it diverges)."""
    _, Y = ce150.simulate(vals, t, U, x0=x0, config=config, substeps=1)
    e = Y[:, which] - y
    return float(e @ e) if np.all(np.isfinite(e)) else float("inf")


def bounded(experiment: str, init: Mapping[str, float], lower: dict[str, float]):
    """The lower bounds of a grey-box fit (``lower``, returned), an --init below one refused
    in one line before fitting (the fit would start outside them and diverge)."""
    for k, lo in lower.items():
        if k in init and not init[k] >= lo:
            raise InputError(f"{experiment}: --init {k}={init[k]:g}: {k} is at least {lo:g} "
                             f"{ce150.UNITS[k]} in this fit (its bound); start it there or above")
    return lower


def commands(n: int, **levels) -> np.ndarray:
    """The N×2 input matrix [u1, u2] with the given columns or constant levels (others 0)."""
    U = np.zeros((n, 2))
    for i, name in enumerate(ce150.INPUTS):
        if name in levels:
            U[:, i] = levels[name]
    return U
