"""The CasADi grey-box engine and the dynamic CE150 experiments on virtual-rig data:
each estimate within a few standard errors and a stated relative tolerance of the truth."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from heli_id import experiments
from heli_id.errors import InputError
from heli_id.io.params import read_params
from heli_id.workflows.runner import run_experiment
from heli_id.cli import cli

from conftest import make_record, within


@pytest.fixture(scope="module")
def truth_file(rig):
    return rig["files"]["truth.toml"]


def _b_levels(rig):
    doc = tomllib.loads(open(rig["files"]["truth.toml"]).read())
    return {float(k): v for k, v in doc["provenance"][0]["options"]["B_elev_vs_u1"].items()}


def test_body_dynamics_nonlinear_multi_level(rig, truth_file):
    f = rig["files"]
    o = run_experiment("body-dynamics", [f[f"body_dynamics_{k}.csv"] for k in ("03", "06", "09")],
                       params=[truth_file])
    t = rig["truth"]
    p = o.result.parameters["I_elev"]
    assert within(p.value, t["I_elev"], p.stderr, k=4, rel=0.01), (p, t["I_elev"])
    levels = o.result.diagnostics["B_elev_vs_u1"]
    truth_b = _b_levels(rig)
    assert len(levels) == 3
    for lv in levels:
        tb = min(truth_b.items(), key=lambda kv: abs(kv[0] - lv["u1"]))[1]
        assert within(lv["B_elev"], tb, lv["stderr"], k=4, rel=0.03), (lv, tb)
    line = o.result.diagnostics["B_elev_line"]
    assert line["B1"] > 0                        # damping grows with rotor speed
    assert o.result.diagnostics["fit_percent"] > 95


@pytest.mark.parametrize("method, rel", [("peaks", 0.05), ("linear", 0.03)])
def test_linear_methods_agree_with_nonlinear(rig, truth_file, method, rel):
    o = run_experiment("body-dynamics", [rig["files"]["body_dynamics_06.csv"]],
                       params=[truth_file], options={"method": method})
    t = rig["truth"]
    p = o.result.parameters["I_elev"]
    assert abs(p.value - t["I_elev"]) < rel * t["I_elev"]
    assert within(p.value, t["I_elev"], p.stderr, k=5)


def test_body_dynamics_azimuth(rig, truth_file):
    o = run_experiment("body-dynamics", [rig["files"]["body_dynamics_azim.csv"]],
                       params=[truth_file], options={"axis": "azim"})
    t = rig["truth"]
    for k, rel in (("I_azim", 0.02), ("B_azim", 0.03)):
        p = o.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=4, rel=rel), (k, p, t[k])


def test_single_and_multiple_shooting_agree(rig, truth_file):
    r = {}
    for sh in ("single", "multiple"):
        o = run_experiment("body-dynamics", [rig["files"]["body_dynamics_03.csv"]],
                           params=[truth_file], options={"shooting": sh})
        r[sh] = o.result.parameters
        assert o.result.diagnostics["shooting"] == sh
    for k in ("I_elev", "B_elev"):
        assert r["single"][k].value == pytest.approx(r["multiple"][k].value, rel=1e-5)
        assert r["single"][k].stderr == pytest.approx(r["multiple"][k].stderr, rel=1e-3)


@pytest.mark.parametrize("motor, file, T", [("main", "motor_dynamics.csv", "T1"),
                                            ("side", "motor_dynamics_side.csv", "T2")])
def test_motor_dynamics_recovers_T_and_order(rig, truth_file, motor, file, T):
    o = run_experiment("motor-dynamics", [rig["files"][file]], params=[truth_file],
                       options={"motor": motor})
    p = o.result.parameters[T]
    assert within(p.value, rig["truth"][T], p.stderr, k=4, rel=0.03), (p, rig["truth"][T])
    n = "n1" if motor == "main" else "n2"
    assert o.result.parameters[n].value == 2     # the rig has second-order lags
    aic = o.result.diagnostics["aic_by_order"]
    assert aic["2"] < aic["1"]


def test_cross_coupling_recovers_lead_lag(rig, truth_file):
    o = run_experiment("cross-coupling", [rig["files"]["cross_coupling.csv"]], params=[truth_file])
    t = rig["truth"]
    for k, rel in (("K_r", 0.05), ("T0r", 0.2), ("Tpr", 0.2)):
        p = o.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=4, rel=rel), (k, p, t[k])


def test_gyro_gain_recovers_truth(rig, truth_file):
    o = run_experiment("gyro-gain", [rig["files"]["gyro.csv"]], params=[truth_file])
    p = o.result.parameters["K_gyro"]
    t = rig["truth"]["K_gyro"]
    assert within(p.value, t, p.stderr, k=4, rel=0.03), (p, t)
    assert o.result.diagnostics["stderr_newey_west"] >= o.result.diagnostics["stderr_white_noise"]
    q = run_experiment("gyro-gain", [rig["files"]["gyro.csv"]], params=[truth_file],
                       options={"method": "quasi-static"})
    assert q.result.parameters["K_gyro"].stderr > p.stderr   # the quasi-static balance is cruder


def test_upstream_uncertainty_is_propagated(rig, tmp_path, truth_file):
    # the same upstream values with a 1 % standard error on tau_g: the stderr must grow
    doc = open(truth_file).read().replace(
        '[parameters.tau_g]\nvalue = {}'.format(rig["truth"]["tau_g"]),
        '[parameters.tau_g]\nstderr = {}\nvalue = {}'.format(0.01 * rig["truth"]["tau_g"],
                                                          rig["truth"]["tau_g"]))
    assert "stderr" in doc
    noisy = tmp_path / "noisy.toml"
    noisy.write_text(doc)
    a = run_experiment("motor-dynamics", [rig["files"]["motor_dynamics.csv"]], params=[truth_file],
                       options={"order": "2"})
    b = run_experiment("motor-dynamics", [rig["files"]["motor_dynamics.csv"]], params=[noisy],
                       options={"order": "2"})
    assert b.result.parameters["T1"].stderr > 1.2 * a.result.parameters["T1"].stderr


def test_flat_and_short_records_are_refused(truth_file):
    up = read_params(truth_file)
    t = np.arange(0, 20, 0.01)
    flat = make_record({"t": t, "u1": np.full(t.size, 0.3), "elev": np.full(t.size, 0.5)})
    with pytest.raises(InputError, match="too flat"):
        experiments.get("body-dynamics").fit([flat], up)
    with pytest.raises(InputError, match="too short|too flat"):
        experiments.get("body-dynamics").fit([flat], up, {"method": "peaks"})
    step = make_record({"t": t, "u1": np.full(t.size, 0.3), "elev": 0.5 + 0 * t})
    with pytest.raises(InputError, match="never changes"):
        experiments.get("motor-dynamics").fit([step], up)


def test_validate_command(rig, runner, truth_file):
    res = runner.invoke(cli, ["validate", truth_file, rig["files"]["arx_prbs_validation.csv"],
                              "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)["diagnostics"]
    assert d["setup"] == "azimuth-fixed" and d["fit_percent"]["y_elev"] > 97
