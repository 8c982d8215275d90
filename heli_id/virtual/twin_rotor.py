"""The virtual twin rotor: the physical characterisation of its arm (``spec/rigs-3dof.md``),
simulated with known truth, beside the paper's real thrust table.

- ``center_of_mass.csv``: the arm on two load cells ``d`` apart, put down eight times (each
  placement lands within about 1 mm of the nominal spot); cells of 0.01 N noise.
- ``pendulum_1.csv``, ``pendulum_2.csv``: two small swings about a pivot ``L`` from the centre
  of mass, the *nonlinear* pendulum I_O·θ'' = −m·g·L·sin θ − c·θ' integrated finely and
  sampled at 100 Hz with an encoder of 2¹² counts per turn; the mass and L as measured with
  a scale and a rule (their errors in ``mass_stderr``, ``L_stderr``).
- ``principal_inertia.csv``: moments about eight oblique axes (0.1 % noise) with I_x, I_y
  measured on their own (0.02 %), the paper's arm (α = 5.35°) scaled by the draw.
- ``thrust_pwm.csv``: the paper's Table 3 (real data), unchanged.

The truth is written beside them as ``truth.toml``.
"""

from __future__ import annotations

import math
import os

import numpy as np

from heli_id.constants import GRAVITY
from heli_id.io.atomic import write_text
from heli_id.io.params import Parameter, ParameterSet
from heli_id.virtual import Folder

UNITS = {"com_a": "m", "com_b": "m", "weight": "N", "period": "s", "I_O": "kg*m^2",
         "I_C": "kg*m^2", "I_xy": "kg*m^2", "I_max": "kg*m^2", "I_min": "kg*m^2", "alpha": "rad"}
PAPER_ARM = (38_442_548.43e-9, 672_100.80e-9, math.radians(5.35))   # I_max, I_min [kg·m²], α
DT = 0.01


def draw_truth(seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed + 3000)

    def around(v, s):
        return float(v * (1 + s * (2 * rng.random() - 1)))
    tr = {"mass": around(0.85, 0.1), "d": 0.30, "L": around(0.12, 0.1), "I_C": around(0.004, 0.15),
          "damping": around(2e-4, 0.3), "scale": around(1.0, 0.1)}
    tr["com_a"] = around(0.137, 0.05)
    return tr


def pendulum_swing(tr, rng, amplitude: float, duration: float = 30.0) -> dict[str, np.ndarray]:
    """A swing of the nonlinear pendulum of ``tr`` from ``amplitude`` [rad] at rest, logged
    at 100 Hz by a 4096-count encoder with 2e-4 rad of noise: columns t, theta."""
    from scipy.integrate import solve_ivp

    m, L, c = tr["mass"], tr["L"], tr["damping"]
    IO = tr["I_C"] + m * L * L
    n = int(round(duration / DT)) + 1
    t = DT * np.arange(n)
    sol = solve_ivp(lambda _, x: [x[1], (-m * GRAVITY * L * math.sin(x[0]) - c * x[1]) / IO],
                    (0.0, t[-1]), [amplitude, 0.0], method="DOP853", t_eval=t, rtol=1e-11,
                    atol=1e-13)
    theta = sol.y[0]
    q = 2 * math.pi / 4096
    theta = np.round((theta + 2e-4 * rng.standard_normal(n)) / q) * q
    return {"t": t, "theta": theta}


def _placements(tr, rng, n: int = 8) -> dict[str, np.ndarray]:
    W = tr["mass"] * GRAVITY
    a = tr["com_a"] + 0.001 * rng.standard_normal(n)
    F2 = W * a / tr["d"]
    return {"F1": W - F2 + 0.01 * rng.standard_normal(n), "F2": F2 + 0.01 * rng.standard_normal(n)}


def _principal(tr, rng):
    Imax, Imin, alpha = PAPER_ARM[0] * tr["scale"], PAPER_ARM[1] * tr["scale"], PAPER_ARM[2]
    c, R = (Imax + Imin) / 2, (Imax - Imin) / 2
    Ix, Iy, Ixy = c + R * math.cos(2 * alpha), c - R * math.cos(2 * alpha), -R * math.sin(2 * alpha)
    th = np.radians(np.linspace(15.0, 165.0, 8))
    IL = Ix * np.cos(th) ** 2 + Iy * np.sin(th) ** 2 - 2 * Ixy * np.sin(th) * np.cos(th)
    IL = IL + 1e-3 * Ix * rng.standard_normal(th.size)
    se_x, se_y = 2e-4 * Ix, 2e-4 * Iy
    meta = {"I_x": Ix + se_x * rng.standard_normal(), "I_y": Iy + se_y * rng.standard_normal(),
            "I_x_stderr": se_x, "I_y_stderr": se_y}
    return {"theta [deg]": np.degrees(th), "I_L": IL}, meta, {"I_xy": Ixy, "I_max": Imax,
                                                             "I_min": Imin, "alpha": alpha}


def thrust_table(rig_id: str) -> str:
    """The paper's real thrust table (``heli_id/data/thrust_pwm.csv``) with its ``# rig:``
    line naming ``rig_id``: every file of one generated rig carries the same id (a fit that
    takes the thrust table with the rig's other results refuses a rig mismatch)."""
    with open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "data",
                           "thrust_pwm.csv"), encoding="utf-8") as fh:
        lines = fh.read().splitlines(keepends=True)
    return "".join(f"# rig: {rig_id}\n" if ln.startswith("# rig:") else ln for ln in lines)


def generate(out, seed: int = 1, rig_id: str | None = None) -> dict[str, str]:
    """Write the twin rotor's characterisation logs, its thrust table and ``truth.toml``."""
    rig_id = rig_id or f"twin-rotor-seed{seed}"
    tr = draw_truth(seed)
    rng = np.random.default_rng(seed + 3100)
    folder = Folder(out, {"rig": rig_id, "source": f"heli-id virtual twin rotor, seed {seed}"})
    folder.put("center_of_mass.csv", _placements(tr, rng),
               {"experiment": "center-of-mass: the arm on two load cells, eight placements",
                "d": tr["d"]}, 9)
    m_se, L_se = 0.001, 0.0005
    meta = {"mass": round(tr["mass"] + m_se * rng.standard_normal(), 5),
            "L": round(tr["L"] + L_se * rng.standard_normal(), 5),
            "mass_stderr": m_se, "L_stderr": L_se}
    for k, amp in ((1, 0.06), (2, 0.045)):
        folder.put(f"pendulum_{k}.csv", pendulum_swing(tr, rng, amp),
                   {"experiment": f"pendulum-inertia: swing {k} about the pivot", **meta})
    cols, pmeta, mohr = _principal(tr, rng)
    folder.put("principal_inertia.csv", cols,
               {"experiment": "principal-inertia: moments about eight oblique axes", **pmeta}, 9)
    write_text(folder.path("thrust_pwm.csv"), thrust_table(rig_id))
    IO = tr["I_C"] + tr["mass"] * tr["L"] ** 2
    truth = {"com_a": tr["com_a"], "com_b": tr["d"] - tr["com_a"],
             "weight": tr["mass"] * GRAVITY, "I_O": IO, "I_C": tr["I_C"],
             "period": 2 * math.pi * math.sqrt(IO / (tr["mass"] * GRAVITY * tr["L"])), **mohr}
    folder.truth(ParameterSet(
        {k: Parameter(float(v), UNITS[k], None, "virtual-rig") for k, v in truth.items()}, {},
        rig_id, "twin-rotor",
        [{"experiment": "virtual-rig", "options": {
            "note": "truth of the simulated twin-rotor arm (the period is the small-"
                    "oscillation one); the thrust table is the paper's real data",
            "mass_kg": tr["mass"], "L_m": tr["L"]}}]))
    return folder.files
