"""The measured Quanser logs in ../shared/real/quanser-lab (skipped when absent): the static
characteristic and the oscillation on each of the three repetitions, how well each model fits,
how closely the repetitions agree, and K1-K3 from the closed-loop runs."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from heli_id.workflows.runner import run_experiment

from conftest import REAL

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason="measured logs not present")
GEOM = {"l_c": 0.46, "l_h": 0.66, "l_p": 0.175, "m_c": 1.92, "m_p": 0.72}


def logs(rep):
    return sorted(glob.glob(os.path.join(REAL, f"{rep}_Elev_*.csv")))


@pytest.fixture(scope="module")
def static():
    return {rep: run_experiment("elevation-static", logs(rep), sets=GEOM) for rep in "123"}


@pytest.fixture(scope="module")
def dynamics(static):
    """elevation-dynamics of each repetition, from its own static fit: fitted once, read by
    the tests below."""
    return {rep: run_experiment("elevation-dynamics", logs(rep), sets=GEOM,
                                upstream=static[rep].params) for rep in "123"}


def test_elevation_static_on_each_repetition(static):
    vs0 = []
    for rep, o in static.items():
        d = o.result.diagnostics
        assert d["n_logs"] == 5                       # 3 V and 4 V never lift the arm
        assert any("did not lift off" in w for w in o.result.warnings)
        assert d["rmse_deg"] < 2.0
        assert d["rmse_deg_by_model"]["point-mass"] > 5.0    # the point-mass balance misses
        vs0.append(o.result.parameters["V_s0"].value)
    assert np.std(vs0) / np.mean(vs0) < 0.1           # the repetitions agree


def test_elevation_dynamics_on_each_repetition(dynamics):
    wn = []
    for rep in "123":
        o = dynamics[rep]
        rows = o.result.diagnostics["per_voltage"]
        assert len(rows) >= 4
        wn.append([r["omega_n"] for r in rows[:4]])
        assert all(0 < r["zeta"] < 0.2 for r in rows[:4])
    wn = np.array(wn)
    assert np.max(np.std(wn, axis=0) / np.mean(wn, axis=0)) < 0.05


def test_flight_dynamics_on_the_closed_loop_runs():
    k2 = []
    for run in ("1", "2", "3"):
        o = run_experiment("flight-dynamics", [os.path.join(REAL, f"Data_run{run}.csv")],
                           options={"t_start": 0.1})
        p = o.result.parameters
        assert p["K1"].value > 0 and p["K2"].value > 0 and p["K3"].value < 0
        k2.append(p["K2"].value)
    assert np.std(k2) / np.mean(k2) < 0.1


def test_repetitions_agree_within_their_errors_and_poor_fits_are_left_out(dynamics):
    """Issue 24: the sinusoid's errors carry its misfit (Newey-West): the three repetitions'
    ωn at each voltage agree within 3 combined standard errors (the white-noise ones put them
    5-60 apart); fits below 60 % (2_Elev_9: 7.9 %) are flagged and left out of J_e."""
    rows = {}
    for rep in "123":
        o = dynamics[rep]
        per = o.result.diagnostics["per_voltage"]
        for r in per:
            assert r["excluded"] == (r["fit_percent"] < 60)
            rows.setdefault(r["vs"], []).append(r)
        used = [r for r in per if not r["excluded"]]
        w = np.array([1 / r["J_e_se"] ** 2 for r in used])
        J = np.array([r["J_e"] for r in used])
        assert o.result.parameters["J_e"].value == pytest.approx(np.sum(w * J) / np.sum(w))
        if rep == "2":
            bad = next(r for r in per if r["vs"] == 18.0)
            assert bad["fit_percent"] < 10 and bad["excluded"]
            assert any("below 60 %, left out of Je/|L2|" in w_ for w_ in o.result.warnings)
    z_hac, z_white = [], []
    for vs, rs in rows.items():
        rs = [r for r in rs if not r["excluded"]]
        for i in range(len(rs)):
            for j in range(i + 1, len(rs)):
                d = abs(rs[i]["omega_n"] - rs[j]["omega_n"])
                z_hac.append(d / np.hypot(rs[i]["omega_n_se"], rs[j]["omega_n_se"]))
                z_white.append(d / np.hypot(rs[i]["omega_n_se_white"], rs[j]["omega_n_se_white"]))
    assert len(z_hac) >= 8
    assert max(z_hac) < 3.0, z_hac
    assert np.median(z_white) > 5, z_white


def test_a_thrust_constant_of_the_wrong_sign_is_said():
    """m_p = 0.654 kg (the source's 1.308 kg for both motors, halved): the counterweight then
    outweighs the motors and K_f comes out negative; that is said."""
    o = run_experiment("elevation-static", logs("1"), sets=dict(GEOM, m_p=0.654))
    assert o.result.parameters["K_f"].value < 0
    assert any(w.startswith("K_f = -0.01") and "has the wrong sign" in w
               for w in o.result.warnings), o.result.warnings
