"""Twin rotor: the paper's thrust table (check figure), centre of mass, pendulum inertia and
principal inertia against simulated truths."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from heli_id import experiments
from heli_id.workflows.runner import run_experiment

from conftest import make_record, within

ROOT = Path(__file__).resolve().parent.parent


def test_thrust_curve_check_figure():
    o = run_experiment("thrust-curve", [str(ROOT / "datasets/twin-rotor/thrust_pwm.csv")],
                       options={"direction": "duty"})
    k = o.result.parameters["thrust_proportional_k"]
    assert k.value == pytest.approx(46.9, abs=0.1) and k.unit == "%/N"
    assert abs(k.value - 46.9345) < 2 * k.stderr
    assert set(o.result.diagnostics["aicc"]) == {"proportional", "affine", "quadratic"}
    f = run_experiment("thrust-curve", [str(ROOT / "datasets/twin-rotor/thrust_pwm.csv")])
    assert f.result.parameters["thrust_proportional_k"].unit == "N/%"


def test_center_of_mass():
    rng = np.random.default_rng(0)
    W, a, d = 4.2, 0.137, 0.30
    F2 = W * a / d + 0.01 * rng.standard_normal(20)
    F1 = W - W * a / d + 0.01 * rng.standard_normal(20)
    r = experiments.get("center-of-mass").fit([make_record({"F1": F1, "F2": F2}, {"d": d})])
    p = r.parameters["com_a"]
    assert within(p.value, a, p.stderr, k=4, rel=0.02)
    assert within(r.parameters["weight"].value, W, r.parameters["weight"].stderr, k=4, rel=0.01)


def test_pendulum_inertia():
    """Two swings of the nonlinear pendulum (the virtual twin rotor): the small-oscillation
    period within a few standard errors, although a 0.06 rad swing is 2e-4 slower (about 60
    of the fit's standard errors) than a vanishing one."""
    from heli_id.virtual import twin_rotor

    tr = twin_rotor.draw_truth(5)
    rng = np.random.default_rng(11)
    m, L = tr["mass"], tr["L"]
    I_O = tr["I_C"] + m * L * L
    recs = [make_record(twin_rotor.pendulum_swing(tr, rng, amp),
                        {"mass": m, "L": L, "mass_stderr": 0.001, "L_stderr": 0.0005})
            for amp in (0.06, 0.045)]
    r = experiments.get("pendulum-inertia").fit(recs)
    period = 2 * math.pi * math.sqrt(I_O / (m * 9.81 * L))
    for k, v, rel in (("I_O", I_O, 0.01), ("I_C", tr["I_C"], 0.05), ("period", period, 1e-4)):
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=rel), (k, p, v)


def test_principal_inertia_mohr():
    """The paper's arm, measured about eight oblique axes with 0.1 % noise, and I_x, I_y with
    their own uncertainty: every number within a few standard errors of the truth."""
    Imax, Imin, alpha = 38_442_548.43e-9, 672_100.80e-9, math.radians(5.35)  # the paper's arm
    c, R = (Imax + Imin) / 2, (Imax - Imin) / 2
    Ix = c + R * math.cos(2 * alpha)
    Iy = c - R * math.cos(2 * alpha)
    Ixy = -R * math.sin(2 * alpha)
    rng = np.random.default_rng(3)
    th = np.radians(np.linspace(15.0, 165.0, 8))
    IL = Ix * np.cos(th) ** 2 + Iy * np.sin(th) ** 2 - 2 * Ixy * np.sin(th) * np.cos(th)
    IL = IL + 1e-3 * Ix * rng.standard_normal(th.size)
    se_x, se_y = 2e-4 * Ix, 2e-4 * Iy
    Ix_m, Iy_m = Ix + se_x * rng.standard_normal(), Iy + se_y * rng.standard_normal()
    r = experiments.get("principal-inertia").fit(
        [make_record({"theta": th, "I_L": IL}, {"I_x": Ix_m, "I_y": Iy_m, "I_x_stderr": se_x,
                                                "I_y_stderr": se_y})])
    assert r.diagnostics["dof"] == th.size - 1
    for k, v, rel in (("I_xy", Ixy, 0.05), ("I_max", Imax, 2e-3), ("I_min", Imin, 0.05),
                      ("alpha", alpha, 0.05)):
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=rel), (k, p, v)
    assert math.degrees(r.parameters["alpha"].value) == pytest.approx(5.35, abs=0.3)
