"""What the Quanser experiments share: geometry lookup, encoder elevation with its offset,
IMU angles and Euler rates (``spec/rigs-3dof.md``)."""

from __future__ import annotations

import numpy as np

from heli_id.constants import GRAVITY
from heli_id.errors import InputError
from heli_id.io.record import Record
from heli_id.models import quanser


# the Quanser 3-DOF helicopter's encoders, counts per revolution (metadata ``elev_counts``,
# ``pitch_counts``, ``travel_counts`` give another rig's)
ENCODER_COUNTS = {"elev": 4096, "pitch": 4096, "travel": 8192}


def encoder_quantum(rec: Record, name: str) -> float:
    """The resolution [rad] of encoder ``name``: the step the log shows when it moves, else
    2π over its counts per revolution (metadata ``NAME_counts``, default the Quanser's)."""
    from heli_id.solvers.signals.noise import quantum

    q = quantum(rec.signal(name))
    if q > 0:
        return q
    return 2 * np.pi / rec.meta_float(f"{name}_counts", ENCODER_COUNTS[name])


def geometry(rec: Record, upstream, *, needed_by: str, required: bool = True):
    """lc, lh, lp, mc, mp from the record's metadata (``--set``) or a ``--params`` file."""
    g, missing = {}, []
    for k in quanser.GEOMETRY_KEYS:
        if rec.has_meta(k):
            g[k] = rec.meta_float(k)
        elif k in upstream:
            g[k] = upstream.value(k)
        else:
            missing.append(k)
    g["g"] = rec.meta_float("g", GRAVITY)
    if missing:
        if not required:
            return None
        raise InputError(f"{rec.label}: {needed_by} needs the geometry {', '.join(missing)} "
                         f"(metadata, --set {missing[0]}=VALUE, or a --params file)")
    return g


def geometry_parameters(geom, experiment: str) -> dict:
    """The geometry an experiment used, as parameters (no standard error: given, not fitted),
    so that the rig's parameter file is enough to build its model."""
    from heli_id.io.params import Parameter

    return {k: Parameter(float(geom[k]), quanser.UNITS[k], None, f"{experiment} (geometry given)")
            for k in quanser.GEOMETRY_KEYS}


def elevation(rec: Record, upstream) -> np.ndarray:
    """Encoder elevation [rad], horizontal = 0: the column plus ``e_offset`` when identified."""
    e = rec.signal("elev")
    if "e_offset" in upstream:
        e = e + upstream.value("e_offset")
    return e


def imu_angles(rec: Record) -> tuple[np.ndarray, np.ndarray]:
    """Accelerometer angles: p = atan2(ay, az), e = atan2(ax, √(ay² + az²))."""
    ax, ay, az = (rec.signal(f"acc_{c}") for c in "xyz")
    return np.arctan2(ay, az), np.arctan2(ax, np.sqrt(ay * ay + az * az))


def euler_rates(p, e, gx, gy, gz):
    """Gyro rates to Euler rates with T(p, e) of the spec."""
    sp, cp, te, ce = np.sin(p), np.cos(p), np.tan(e), np.cos(e)
    dp = gx + sp * te * gy + cp * te * gz
    de = cp * gy - sp * gz
    dl = sp / ce * gy + cp / ce * gz
    return dp, de, dl


def voltages(rec: Record) -> tuple[np.ndarray, np.ndarray]:
    """v_f, v_b as columns, or constant levels from the metadata."""
    out = []
    for k in ("v_f", "v_b"):
        if rec.has(k):
            out.append(rec.signal(k))
        elif rec.has_meta(k):
            out.append(np.full(rec.n, rec.meta_float(k)))
        else:
            raise InputError(f"{rec.label}: needs '{k}' as a column or metadata (--set {k}=VALUE)")
    return out[0], out[1]
