"""The measured Quanser logs in ../shared/real/quanser-lab (skipped when absent): the static
characteristic and the oscillation on each of the three repetitions, how well each model fits,
how closely the repetitions agree, and K1-K3 from the closed-loop runs."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from heli_id.runner import run_experiment

from conftest import REAL

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason="measured logs not present")
GEOM = {"l_c": 0.46, "l_h": 0.66, "l_p": 0.175, "m_c": 1.92, "m_p": 0.72}


def logs(rep):
    return sorted(glob.glob(os.path.join(REAL, f"{rep}_Elev_*.csv")))


@pytest.fixture(scope="module")
def static():
    return {rep: run_experiment("elevation-static", logs(rep), sets=GEOM) for rep in "123"}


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


def test_elevation_dynamics_on_each_repetition(static):
    wn = []
    for rep in "123":
        o = run_experiment("elevation-dynamics", logs(rep), sets=GEOM,
                           upstream=static[rep].params)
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
