"""Monte Carlo checks of the reported uncertainty (quality.md).

Over many noisy synthetic records with known truth, the 95 % intervals (θ ± t_dof·se) must
cover the truth 92-98 % of the time for the linear-in-parameters experiments, and the
estimates must scatter no more than 1.2× the reported standard error on average.
A light run (fixed seeds, 400 records) is the default; the full one (2 000) is marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import t as student

from heli_id import experiments
from heli_id.experiments.ce150.gravity_torque import rest_angle
from heli_id.io.params import Parameter, ParameterSet

from conftest import make_record


def _coverage(estimates, stderrs, dofs, truth):
    est, se = np.asarray(estimates), np.asarray(stderrs)
    q = student.ppf(0.975, np.asarray(dofs))
    covered = np.abs(est - truth) <= q * se
    return covered.mean(), est.std(ddof=1) / se.mean()


def gravity_mc(n, seed=11):
    rng = np.random.default_rng(seed)
    tau, sigma = 0.0383, 2e-3
    dm = np.array([0.005, 0.01, 0.02, 0.03, 0.005, 0.01, 0.02, 0.03])
    l0 = np.repeat([0.10, 0.15], 4)
    M = dm * 9.81 * l0
    psi = rest_angle(tau, M, np.pi / 2)
    exp = experiments.get("gravity-torque")
    est, se, dof = [], [], []
    for _ in range(n):
        rec = make_record({"delta_m": dm, "l0": l0, "elev": psi + sigma * rng.standard_normal(8)})
        r = exp.fit([rec])
        p = r.parameters["tau_g"]
        est.append(p.value); se.append(p.stderr); dof.append(r.diagnostics["dof"])
    return _coverage(est, se, dof, tau)


def motor_mc(n, seed=12):
    rng = np.random.default_rng(seed)
    a, b, tg, sigma = 0.105, 0.00936, 0.136, 2e-3
    u = np.r_[np.linspace(-0.4, -0.1, 4), np.linspace(0.1, 1.0, 10)]
    psi = np.arcsin((a * u * np.abs(u) + b * u) / tg)
    exp = experiments.get("motor-static")
    up = ParameterSet({"tau_g": Parameter(tg, "N*m")})
    out = {"a1": ([], []), "b1": ([], [])}
    dofs = []
    for _ in range(n):
        rec = make_record({"u1": u, "elev": psi + sigma * rng.standard_normal(u.size)})
        r = exp.fit([rec], up)
        for k in out:
            out[k][0].append(r.parameters[k].value); out[k][1].append(r.parameters[k].stderr)
        dofs.append(r.diagnostics["dof"])
    return {k: _coverage(e, s, dofs, {"a1": a, "b1": b}[k]) for k, (e, s) in out.items()}


def test_gravity_torque_coverage_light():
    cov, scatter = gravity_mc(400)
    assert 0.92 <= cov <= 0.98, cov
    assert scatter <= 1.2, scatter


def test_motor_static_coverage_light():
    for k, (cov, scatter) in motor_mc(400).items():
        assert 0.92 <= cov <= 0.98, (k, cov)
        assert scatter <= 1.2, (k, scatter)


@pytest.mark.slow
def test_gravity_torque_coverage_full():
    cov, scatter = gravity_mc(2000, seed=21)
    assert 0.93 <= cov <= 0.97, cov
    assert 0.8 <= scatter <= 1.2, scatter


@pytest.mark.slow
def test_motor_static_coverage_full():
    for k, (cov, scatter) in motor_mc(2000, seed=22).items():
        assert 0.93 <= cov <= 0.97, (k, cov)
        assert 0.8 <= scatter <= 1.2, (k, scatter)


def calibration_mc(n, seed=13):
    rng = np.random.default_rng(seed)
    k, y0, sigma = 1 / np.pi, -0.5, 3e-4
    ang = np.radians(np.arange(-30, 61, 10.0))
    exp = experiments.get("sensor-calibration")
    est, se, dof = [], [], []
    for _ in range(n):
        y = k * ang + y0 + sigma * rng.standard_normal(ang.size)
        rec = make_record({"angle": ang, "y": y}, text={"axis": ["elev"] * ang.size})
        r = exp.fit([rec])
        est.append(r.parameters["k_elev"].value); se.append(r.parameters["k_elev"].stderr)
        dof.append(r.diagnostics["elev"]["dof"])
    return _coverage(est, se, dof, k)


def test_sensor_calibration_coverage_light():
    cov, scatter = calibration_mc(400)
    assert 0.92 <= cov <= 0.98, cov
    assert scatter <= 1.2, scatter


def body_mc(n, seed=14):
    """The grey-box engine's covariance: scatter of I, B over noisy releases."""
    from heli_id.virtual import ce150 as v

    tr = v.draw_truth(1)
    est, se = [], []
    for k in range(n):
        rng = np.random.default_rng(seed + k)
        d = v._release(tr, rng, "elev", 0.35, 0.2, 20.0, tr["B_elev"])
        rec = make_record({"t": d["t"], "u1": d["u1"], "y_elev": d["y_elev"]})
        up = ParameterSet({k_: Parameter(tr[k_], "") for k_ in ("tau_g", "a1", "b1", "k_elev",
                                                                "y_elev0")})
        r = experiments.get("body-dynamics").fit([rec], up, {"shooting": "single"})
        est.append([r.parameters["I_elev"].value, r.parameters["B_elev"].value])
        se.append([r.parameters["I_elev"].stderr, r.parameters["B_elev"].stderr])
    est, se = np.array(est), np.array(se)
    truth = np.array([tr["I_elev"], tr["B_elev"]])
    return est, se, truth


def test_greybox_scatter_matches_stderr_light():
    est, se, truth = body_mc(12)
    ratio = est.std(axis=0, ddof=1) / se.mean(axis=0)
    assert np.all(ratio < 1.6), ratio          # 12 draws: the ratio itself scatters by ~20 %
    assert np.all(np.abs(est.mean(axis=0) - truth) < 4 * se.mean(axis=0) / np.sqrt(12))


@pytest.mark.slow
def test_greybox_scatter_matches_stderr_full():
    est, se, truth = body_mc(100, seed=114)
    ratio = est.std(axis=0, ddof=1) / se.mean(axis=0)
    assert np.all(ratio < 1.2), ratio
    z = (est - truth) / se
    assert np.all(np.abs(z.mean(axis=0)) < 0.4)
