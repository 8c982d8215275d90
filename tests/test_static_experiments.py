"""sensor-calibration, gravity-torque and motor-static on virtual-rig data with known truth:
each estimate within a few standard errors *and* a stated relative tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_id import experiments
from heli_id.errors import InputError
from heli_id.io.params import Parameter, ParameterSet
from heli_id.workflows.runner import run_experiment

from conftest import make_record, within


def _chain(rig, tmp_path):
    f = rig["files"]
    cal = run_experiment("sensor-calibration", [f["calibration.csv"]])
    cal.params.write(tmp_path / "cal.toml")
    g = run_experiment("gravity-torque", [f["gravity_torque.csv"]], params=[tmp_path / "cal.toml"])
    g.params.write(tmp_path / "g.toml")
    ga = run_experiment("gravity-torque", [f["gravity_torque_azim.csv"]],
                        params=[tmp_path / "cal.toml"], options={"axis": "azim"})
    ga.params.write(tmp_path / "ga.toml")
    return cal, g, ga


def test_sensor_calibration_recovers_truth(rig, tmp_path):
    cal, _, _ = _chain(rig, tmp_path)
    t = rig["truth"]
    for k, rel in (("k_elev", 1e-3), ("k_azim", 1e-3)):
        p = cal.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=4, rel=rel), (k, p, t[k])
    p = cal.result.parameters["y_elev0"]
    assert within(p.value, t["y_elev0"], p.stderr, k=4) and abs(p.value - t["y_elev0"]) < 1e-3
    assert cal.params.rig_id == "ce150-test"


def test_gravity_torque_recovers_truth_both_axes(rig, tmp_path):
    _, g, ga = _chain(rig, tmp_path)
    t = rig["truth"]
    p = g.result.parameters["tau_g"]
    assert within(p.value, t["tau_g"], p.stderr, k=4, rel=2e-3), (p, t["tau_g"])
    # the calibration's uncertainty is propagated and kept apart
    d = g.result.diagnostics
    assert d["stderr_fit_only"]["tau_g"] <= p.stderr
    p = ga.result.parameters["tau_gext"]
    assert within(p.value, t["tau_gext"], p.stderr, k=4, rel=2e-3), (p, t["tau_gext"])
    assert abs(d["tau_linear"] - t["tau_g"]) < 0.01 * t["tau_g"]
    # -o holds the upstream parameters it used
    assert {"k_elev", "y_elev0", "tau_g"} <= set(g.params.parameters)


@pytest.mark.parametrize("motor, file, a, b", [
    ("main", "motor_static.csv", "a1", "b1"),
    ("side", "motor_static_side.csv", "a2", "b2"),
])
def test_motor_static_staircase_recovers_truth(rig, tmp_path, motor, file, a, b):
    _chain(rig, tmp_path)
    up = tmp_path / ("g.toml" if motor == "main" else "ga.toml")
    o = run_experiment("motor-static", [rig["files"][file]], params=[up],
                       options={"motor": motor})
    t = rig["truth"]
    for k, rel in ((a, 0.01), (b, 0.05)):
        p = o.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=4, rel=rel), (k, p, t[k])
    levels = o.result.diagnostics["levels"]
    assert len(levels) >= 8 and all(lv["n_used"] > 100 for lv in levels if lv["settled"])
    assert all(lv["n_used"] <= lv["n_total"] for lv in levels)


def test_physical_model_symmetry_is_detected(rig, tmp_path):
    _chain(rig, tmp_path)
    o = run_experiment("motor-static", [rig["files"]["motor_static.csv"]],
                       params=[tmp_path / "g.toml"], options={"model": "physical"})
    assert set(o.result.parameters) == {"kappa1", "s1"}
    note = " ".join(o.result.notes)
    assert "a, b, c are only determined up to (k·a, √k·b, k·c)" in note
    abc = o.result.diagnostics["physical_abc"]
    assert not abc["identifiable"] and abc["null_direction_alignment"] > 0.99


def _physical_points(kappa, s, tau_g, noise, seed, n_levels=12):
    from heli_id.experiments.ce150.motor_static import tau_physical

    rng = np.random.default_rng(seed)
    u = np.linspace(0.1, 1.0, n_levels)
    psi = np.arcsin(tau_physical(u, kappa, s) / tau_g) + noise * rng.standard_normal(u.size)
    return make_record({"u1": u, "elev": psi})


def test_physical_model_recovers_kappa_s():
    kappa, s, tg = 0.16, 0.08, 0.2
    rec = _physical_points(kappa, s, tg, 2e-4, 5)
    up = ParameterSet({"tau_g": Parameter(tg, "N*m")})
    r = experiments.get("motor-static").fit([rec], up, {"model": "physical"})
    for k, v, rel in (("kappa1", kappa, 0.02), ("s1", s, 0.1)):
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=rel), (k, p, v)


def test_motor_static_refuses_unidentifiable_input():
    rec = make_record({"u1": [0.5, 0.5, 0.5, 0.5], "elev": [0.1, 0.1, 0.1, 0.1]})
    up = ParameterSet({"tau_g": Parameter(0.04, "N*m")})
    with pytest.raises(InputError, match="same |u1|"):
        experiments.get("motor-static").fit([rec], up)
    with pytest.raises(InputError, match=r"needs tau_g \(fit gravity-torque\)"):
        experiments.get("motor-static").fit([rec], ParameterSet())


def test_gravity_torque_refuses_too_few_trials():
    rec = make_record({"delta_m": [0.01], "l0": [0.1], "elev": [0.5]})
    with pytest.raises(InputError, match="too few"):
        experiments.get("gravity-torque").fit([rec])


def test_sensor_calibration_time_series_with_held_segments():
    rng = np.random.default_rng(2)
    dt, hold = 0.01, 3.0
    angles = np.radians([-20, 0, 15, 30, 45])
    ang = np.repeat(angles, int(hold / dt))
    t = np.arange(ang.size) * dt
    # the body is moved to each angle by hand: a quick exponential approach
    true = np.empty_like(ang)
    x = angles[0]
    for i in range(ang.size):
        x += (ang[i] - x) * (1 - math.exp(-dt / 0.2))
        true[i] = x
    q = 2 / 4096
    y = np.round((0.32 * true - 0.5 + 1e-4 * rng.standard_normal(t.size)) / q) * q
    rec = make_record({"t": t, "angle": ang, "y_elev": y})
    r = experiments.get("sensor-calibration").fit([rec])
    p = r.parameters["k_elev"]
    assert within(p.value, 0.32, p.stderr, k=4, rel=2e-3), p
    assert len(r.tables[0].rows) == 5
