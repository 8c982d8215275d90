"""Quanser 3-DOF: check figures, the model definition, and every experiment on the virtual
rig (truth within a few standard errors and a relative tolerance)."""

from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest

from heli_id.io.params import read_params
from heli_id.models import quanser
from heli_id.runner import run_experiment

from conftest import within


@pytest.fixture(scope="module")
def qrig(tmp_path_factory):
    from heli_id.virtual import quanser as v

    out = tmp_path_factory.mktemp("virtual-quanser")
    files = v.generate(out, seed=4, rig_id="quanser-test")
    truth = {k: p.value for k, p in read_params(files["truth.toml"]).parameters.items()}
    return {"files": files, "dir": str(out), "truth": truth, "truth_file": files["truth.toml"]}


@pytest.mark.parametrize("vs0, kf", [(7.5, 0.133), (6.5, 0.1537)])
def test_check_figures_kf_from_the_reports(vs0, kf):
    assert quanser.kf_from_hover(vs0, quanser.COURSE_GEOMETRY) == pytest.approx(kf, rel=2e-3)


def test_linearisation_gives_the_k_form():
    v = dict(quanser.COURSE_GEOMETRY, K_f=0.133)
    lin = quanser.linearize(v)
    g = quanser.gains(quanser.complete(v))
    for k in ("K1", "K2", "K3"):
        assert lin[k] == pytest.approx(g[k], rel=1e-9)
    vals = quanser.complete(v)
    assert g["K1"] == pytest.approx(vals["l_p"] * 0.133 / vals["J_p"])


def test_encoder_offset_and_hover(qrig, tmp_path):
    f, t = qrig["files"], qrig["truth"]
    off = run_experiment("encoder-offset", [f["rest.csv"]])
    p = off.result.parameters["e_offset"]
    assert abs(p.value - t["e_offset"]) < 0.012      # the accelerometer bias, as noted
    h = run_experiment("hover", [f["hover.csv"]], params=[qrig["truth_file"]])
    p = h.result.parameters["V_s0"]
    hover_voltage = t["V_s0"] + 2 * t["V_dz"]       # the dead band adds to the hover voltage
    assert abs(p.value - hover_voltage) < 0.005 * hover_voltage
    assert {"K_f", "K1", "K2", "K3", "J_e"} <= set(h.result.parameters)


def test_elevation_static_and_dynamics(qrig):
    t = qrig["truth"]
    logs = sorted(glob.glob(os.path.join(qrig["dir"], "elev_*.csv")))
    s = run_experiment("elevation-static", logs, params=[qrig["truth_file"]])
    d = s.result.diagnostics
    assert d["model"] in ("dead-band", "cg-offset+dead-band")     # the rig has a dead band
    assert d["rmse_deg"] < 0.1 and d["rmse_deg_by_model"]["point-mass"] > 3 * d["rmse_deg"]
    for k, rel in (("V_s0", 0.02), ("V_dz", 0.1)):
        p = s.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=4, rel=rel), (k, p, t[k])
    dyn = run_experiment("elevation-dynamics", logs, params=[qrig["truth_file"]])
    p = dyn.result.parameters["J_e"]
    assert abs(p.value - t["J_e"]) < 0.03 * t["J_e"], (p, t["J_e"])
    assert len(dyn.result.diagnostics["per_voltage"]) >= 3


def test_flight_dynamics(qrig):
    o = run_experiment("flight-dynamics", [qrig["files"]["flight.csv"]], params=[qrig["truth_file"]])
    t = qrig["truth"]
    for k, rel in (("K1", 0.04), ("K2", 0.04), ("K3", 0.04)):
        p = o.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=5, rel=rel), (k, p, t[k])
    assert "point_mass" in o.result.diagnostics


def test_imu_noise_and_kalman_tune(qrig, tmp_path):
    f = qrig["files"]
    o = run_experiment("imu-noise", [f["imu_still.csv"], f["imu_running.csv"]])
    peaks = o.result.diagnostics["psd_peaks_hz"]
    for line in (80.0, 190.0):
        assert min(abs(p - line) for p in peaks) < 3.0, peaks
    for c, b in zip("xyz", (0.01, -0.02, 0.015)):
        p = o.result.parameters[f"gyro_bias_{c}"]
        assert within(p.value, b, p.stderr, k=5, rel=0.1)
    Rd = np.array(o.result.matrices["R_d"]["value"])
    assert Rd.shape == (5, 5) and np.all(np.linalg.eigvalsh(Rd) > 0)
    o.params.write(tmp_path / "imu.toml")
    # the filter's model: K1-K3 and the effective hover voltage as flight-dynamics fits them
    fl = run_experiment("flight-dynamics", [f["flight.csv"]], params=[qrig["truth_file"]])
    fl.params.write(tmp_path / "flight.toml")
    k = run_experiment("kalman-tune", [f["flight.csv"]],
                       params=[tmp_path / "flight.toml", tmp_path / "imu.toml"])
    d = k.result.diagnostics
    assert d["mse_tuned_rad2"] < 0.5 * d["mse_start_rad2"]
    assert math.degrees(math.sqrt(d["mse_tuned_rad2"])) < 3.0
    assert np.array(k.result.matrices["Q_d"]["value"]).shape == (6, 6)


def test_flight_transient_is_refused_with_advice(qrig, tmp_path):
    from heli_id.errors import InputError

    text = open(qrig["files"]["flight.csv"]).read().splitlines()
    head = [i for i, ln in enumerate(text) if ln.startswith("t,")][0]
    cols = text[head].split(",")
    row = text[head + 1].split(",")
    row[cols.index("v_f")] = "520"
    text[head + 1] = ",".join(row)
    bad = tmp_path / "transient.csv"
    bad.write_text("\n".join(text))
    with pytest.raises(InputError, match="logging transient: trim it with --t-start"):
        run_experiment("flight-dynamics", [str(bad)], params=[qrig["truth_file"]])


def test_linearize_command_on_a_quanser_file(qrig, runner, tmp_path):
    import json

    from heli_id.cli import cli

    res = runner.invoke(cli, ["model", "linearize", qrig["truth_file"], "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    t = qrig["truth"]
    for k in ("K1", "K2", "K3"):
        assert d["gains"][k] == pytest.approx(t[k], rel=1e-6)
    assert np.asarray(d["A"]).shape == (6, 6) and d["outputs"] == ["pitch", "elev", "travel"]
    # hover writes the geometry it used, so its file alone builds the model
    h = run_experiment("hover", [qrig["files"]["hover.csv"]])
    h.params.write(tmp_path / "hover.toml")
    res = runner.invoke(cli, ["model", "linearize", str(tmp_path / "hover.toml"), "--json"])
    assert res.exit_code == 0, res.output
    assert runner.invoke(cli, ["model", "linearize", qrig["truth_file"], "--elev", "0.1"]).exit_code == 2
