"""A virtual rig for Hammerstein–Wiener fits: a propeller axis with a motor dead band at the
input and mechanical stops at the output, with its truth.

    w = max(v − 1.5, 0) + 0.6·min(v + 1.0, 0)          dead band [−1, 1.5] V
    z = (0.04 s + 0.12)/(s² + 0.8 s + 1.6)·e^(−0.1 s) w  [rad], from rest
    y = min(max(z, −0.05), 0.45) + e                    stops at −0.05 and 0.45 rad

sampled at 50 Hz, e white (σ = 2 mrad by default). The voltage is a staircase of held levels
(a fixed pattern of levels over ±10 V, each held 3 s) with two ramps through the band, so the
record enters the dead zone from both sides and reaches both stops.
"""

from __future__ import annotations

import numpy as np

from heli_id.kinds.hw import estimator as E
from heli_id.kinds.hw import maps

TRUTH = {"v_lower": -1.0, "v_upper": 1.5, "v_slope_lower": 0.6, "den_1": 0.8, "den_2": 1.6,
         "num_v_0": 0.04, "num_v_1": 0.12, "delay": 0.1, "y_lower": -0.05, "y_upper": 0.45}
LEVELS = (0.0, 4.0, 1.0, 8.0, -3.0, 6.0, 2.0, -8.0, 10.0, 0.5, 5.0, -5.0, 3.0, 9.0, -1.5,
          7.0, -10.0, 2.5)


def structure(T: float = 0.02) -> E.Structure:
    return E.Structure(("v",), "y", (maps.MapSpec("deadzone"),), maps.MapSpec("saturation"),
                       "continuous", 2, 1, T, x0="zero", offset=False, delay_free=True)


def voltage(T: float = 0.02, hold: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """(t, v): the staircase, then a ramp from −6 V to 8 V and back."""
    k = int(round(hold / T))
    v = np.repeat(np.asarray(LEVELS, float), k)
    ramp = np.linspace(-6.0, 8.0, 2 * k)
    v = np.r_[v, ramp, ramp[::-1]]
    return np.arange(v.size) * T, v


def record(seed: int = 0, sigma: float = 0.002, T: float = 0.02,
           truth: dict | None = None) -> dict[str, np.ndarray]:
    """The columns t [s], v [V], y [rad] of one record, and ``y_true`` (noise-free)."""
    truth = dict(TRUTH if truth is None else truth)
    s = structure(T)
    t, v = voltage(T)
    theta = np.array([truth[n] for n in s.names(1)], float)
    y0 = E.simulate(s, theta, E.Data(v[:, None], np.zeros(v.size)), 0, 1)
    y = y0 + np.random.default_rng(seed).normal(0.0, sigma, v.size)
    return {"t": t, "v": v, "y": y, "y_true": y0}


def write_csv(path: str, seed: int = 0, sigma: float = 0.002) -> None:
    """The record as a CSV (``t [s], v [V], y [rad]``), its truth in the header."""
    from heli_id.io.csv import write_csv as write

    rec = record(seed, sigma)
    meta = {"source": "heli_id.kinds.hw.virtual (dead band and stops)", "seed": seed,
            "sigma_rad": sigma, **{f"truth_{k}": v for k, v in TRUTH.items()}}
    write(path, {"t [s]": rec["t"], "v [V]": rec["v"], "y [rad]": rec["y"]}, meta)


def generate(out, seed: int = 1, rig_id: str | None = None) -> dict[str, str]:
    """``heli-id datasets generate --rig hw``: an estimation and a validation record (seeds
    ``seed`` and ``seed + 1``, the validation's staircase reversed) and the truth as
    ``truth.toml`` (the parameters' names and units as ``fit hw --input v --output y``
    writes them)."""
    from heli_id.io.params import Parameter, ParameterSet
    from heli_id.kinds.hw.model import parameter_units
    from heli_id.virtual import Folder

    rig_id = rig_id or f"hw-seed{seed}"
    folder = Folder(out, {"rig": rig_id, "source": f"heli-id virtual dead band and stops, seed "
                          f"{seed}"})
    for name, k in (("hw_estimation.csv", seed), ("hw_validation.csv", seed + 1)):
        rec = record(k)
        cols = {"t [s]": rec["t"], "v [V]": rec["v"], "y [rad]": rec["y"]}
        if name == "hw_validation.csv":
            rv = _reversed_record(k)
            cols = {"t [s]": rec["t"], "v [V]": rv["v"], "y [rad]": rv["y"]}
        folder.put(name, cols, {"experiment": "hw: a dead band [-1, 1.5] V, stops at -0.05 "
                                "and 0.45 rad", "noise_rad": 0.002})
    units = parameter_units(structure(), {"v": "V", "y": "rad"})
    folder.truth(ParameterSet({k: Parameter(v, units[k], None, "truth") for k, v in
                               TRUTH.items()}, rig_id=rig_id))
    return folder.files


def _reversed_record(seed: int, sigma: float = 0.002, T: float = 0.02) -> dict:
    s = structure(T)
    _, v = voltage(T)
    v = v[::-1].copy()
    theta = np.array([TRUTH[n] for n in s.names(1)], float)
    y0 = E.simulate(s, theta, E.Data(v[:, None], np.zeros(v.size)), 0, 1)
    return {"v": v, "y": y0 + np.random.default_rng(seed).normal(0.0, sigma, v.size)}
