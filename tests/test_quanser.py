"""Quanser 3-DOF: check figures, the model definition, and every experiment on the virtual
rig (truth within a few standard errors and a relative tolerance)."""

from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest

from heli_id.models import quanser
from heli_id.workflows.runner import run_experiment

from conftest import within


@pytest.fixture(scope="module")
def qrig(quanser_rig):
    return quanser_rig


@pytest.fixture(scope="module")
def qdynamics(qrig):
    """elevation-dynamics of the rig's step logs with the true parameters, fitted once for the
    tests that read it."""
    logs = sorted(glob.glob(os.path.join(qrig["dir"], "elev_*.csv")))
    return run_experiment("elevation-dynamics", logs, params=[qrig["truth_file"]])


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


def test_encoder_offset_carries_the_accelerometer_bias(qrig):
    f, t = qrig["files"], qrig["truth"]
    off = run_experiment("encoder-offset", [f["rest.csv"]])
    p = off.result.parameters["e_offset"]
    # the accelerometer's bias (about 0.45° here) is in the stated error, not hidden by it
    assert within(p.value, t["e_offset"], p.stderr, k=3, rel=0.03), (p, t["e_offset"])
    parts = off.result.diagnostics["stderr_parts_rad"]
    assert parts["acc_bias"] > 10 * parts["noise"]
    # told the accelerometer has no bias, the log's own |a| − g still shows one, and it is used
    naive = run_experiment("encoder-offset", [f["rest.csv"]], options={"acc_bias": 0.0})
    q = naive.result.parameters["e_offset"]
    assert q.stderr > 10 * parts["noise"] and "more than --acc-bias 0" in naive.result.notes[0]
    assert within(q.value, t["e_offset"], q.stderr, k=3, rel=0.03)


def test_hover_numbers_carry_their_errors(qrig, tmp_path):
    f, t = qrig["files"], qrig["truth"]
    h = run_experiment("hover", [f["hover.csv"]], params=[qrig["truth_file"]])
    P = h.result.parameters
    # the hover voltage includes the dead band; V_s0 (the balance) does not
    for k in ("V_hover", "V_s0", "K_f", "K1"):
        assert P[k].stderr is not None and P[k].stderr > 0, k
        assert within(P[k].value, t[k], P[k].stderr, k=4, rel=1e-4), (k, P[k], t[k])
    # from the geometry alone: no standard error, and exactly the point-mass values
    pm = quanser.point_mass_inertias(t)
    for k in ("J_p", "J_e", "J_lambda"):
        assert P[k].stderr is None and P[k].value == pytest.approx(pm[k], rel=1e-12)
    assert P["K3"].stderr is None and P["K3"].value == pytest.approx(t["K3"], rel=1e-9)
    # K2 is the point-mass one (the virtual arm is lighter than its point masses say)
    k2_pm = t["K_f"] * t["l_h"] / pm["J_e"]
    assert within(P["K2"].value, k2_pm, P["K2"].stderr, k=4, rel=1e-4)


def test_hover_without_dead_band_warns_and_without_offset_says_so(qrig, tmp_path):
    from heli_id.errors import InputError
    from heli_id.io.params import ParameterSet, Parameter

    f, t = qrig["files"], qrig["truth"]
    up = ParameterSet({"e_offset": Parameter(t["e_offset"], "rad", 0.01, "test")},
                      rig_kind="quanser")
    h = run_experiment("hover", [f["hover.csv"]], upstream=up)
    assert "V_s0" not in h.result.parameters
    assert any("no dead band V_dz" in w for w in h.result.warnings)
    p = h.result.parameters["V_hover"]
    assert within(p.value, t["V_hover"], p.stderr, k=4, rel=1e-3)
    with pytest.raises(InputError, match=r"hover needs e_offset \(fit encoder-offset\): give"
                                         r".*--params; or, .* --encoder-zero horizontal .*"
                                         r"≈ 0 rad .*≈ \+0.5 rad when zeroed on the table\); "
                                         r"this log's settled elevation reads") as e:
        run_experiment("hover", [f["hover.csv"]])
    # the virtual rig's encoder is zeroed on the table: its hover reads about −e_offset
    assert f"{-t['e_offset']:+.2f} rad, as if zeroed on the table" in str(e.value)


def test_elevation_static_and_dynamics(qrig, qdynamics):
    t = qrig["truth"]
    logs = sorted(glob.glob(os.path.join(qrig["dir"], "elev_*.csv")))
    s = run_experiment("elevation-static", logs, params=[qrig["truth_file"]])
    d = s.result.diagnostics
    assert d["model"] in ("dead-band", "cg-offset+dead-band")     # the rig has a dead band
    assert d["rmse_deg"] < 0.1 and d["rmse_deg_by_model"]["point-mass"] > 3 * d["rmse_deg"]
    for k, rel in (("V_s0", 0.02), ("V_dz", 0.1)):
        p = s.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=4, rel=rel), (k, p, t[k])
    dyn = qdynamics
    p = dyn.result.parameters["J_e"]
    assert within(p.value, t["J_e"], p.stderr, k=4, rel=0.03), (p, t["J_e"])
    assert len(dyn.result.diagnostics["per_voltage"]) >= 3


def test_flight_dynamics(qrig):
    o = run_experiment("flight-dynamics", [qrig["files"]["flight.csv"]], params=[qrig["truth_file"]])
    t = qrig["truth"]
    for k, rel in (("K1", 0.04), ("K2", 0.04), ("K3", 0.04)):
        p = o.result.parameters[k]
        assert within(p.value, t[k], p.stderr, k=5, rel=rel), (k, p, t[k])
    assert "point_mass" in o.result.diagnostics


def test_imu_noise_and_kalman_tune(qrig, tmp_path):
    f, t = qrig["files"], qrig["truth"]
    o = run_experiment("imu-noise", [f["imu_still.csv"], f["imu_running.csv"]])
    peaks = o.result.diagnostics["psd_peaks_hz"]
    for line in (80.0, 190.0):
        assert min(abs(p - line) for p in peaks) < 3.0, peaks
    for c, b in zip("xyz", (0.01, -0.02, 0.015)):
        p = o.result.parameters[f"gyro_bias_{c}"]
        assert within(p.value, b, p.stderr, k=5, rel=0.1)
    Rd = np.array(o.result.matrices["R_d"]["value"])
    assert Rd.shape == (5, 5) and np.all(np.linalg.eigvalsh(Rd) > 0)
    # the still log against the virtual IMU's noise: gyro white 0.004 rad/s plus first-order
    # 0.002 rad/s (τ = 0.2 s), acc white 0.03 plus first-order 0.01 m/s², at e = e_rest, p = 0
    Rs = np.diag(o.result.matrices["R_d_still"]["value"])
    e, g, n = t["e_offset"], 9.81, 4000
    a = math.exp(-0.001 / 0.2)
    ar = (1 + a * a) / (1 - a * a)          # the first-order part's variance is known to less

    def expect(white, slow, gain):
        var = gain * (white ** 2 + slow ** 2)
        sd = gain * math.hypot(white ** 2 * math.sqrt(2 / n), slow ** 2 * math.sqrt(2 * ar / n))
        return var, sd
    rows = [expect(0.03, 0.01, 1 / (g * math.cos(e)) ** 2), expect(0.03, 0.01, 1 / g ** 2),
            expect(0.004, 0.002, 1 + math.tan(e) ** 2), expect(0.004, 0.002, 1.0),
            expect(0.004, 0.002, 1 / math.cos(e) ** 2)]
    for name, value, (var, sd) in zip(o.result.matrices["R_d"]["names"], Rs, rows):
        assert within(value, var, sd, k=4, rel=0.3), (name, value, var, sd)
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
    with pytest.raises(InputError, match="column 'v_f', line .*: 520 V, a logging transient: "
                                         "trim it with --t-start"):
        run_experiment("flight-dynamics", [str(bad)], params=[qrig["truth_file"]])
    # the column named is the one holding the transient's value
    row[cols.index("v_f")], row[cols.index("v_b")] = "3", "524"
    text[head + 1] = ",".join(row)
    bad.write_text("\n".join(text))
    with pytest.raises(InputError, match=f"column 'v_b', line {head + 2}: 524 V, a logging"):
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
    off = run_experiment("encoder-offset", [qrig["files"]["rest.csv"]])
    off.params.write(tmp_path / "offset.toml")
    h = run_experiment("hover", [qrig["files"]["hover.csv"]], params=[tmp_path / "offset.toml"])
    h.params.write(tmp_path / "hover.toml")
    res = runner.invoke(cli, ["model", "linearize", str(tmp_path / "hover.toml"), "--json"])
    assert res.exit_code == 0, res.output
    assert runner.invoke(cli, ["model", "linearize", qrig["truth_file"], "--elev", "0.1"]).exit_code == 2


def test_imu_noise_finds_a_line_8db_above_the_floor():
    """A line 8 dB above a white floor, 30 averaged Welch segments: found at its frequency,
    with no other line; the Welch χ² spread sets the threshold (about 2.5 dB here)."""
    from conftest import make_record

    fs, L = 1000.0, 1024
    n = L * 31 // 2                             # 30 half-overlapping segments
    t = np.arange(n) / fs
    rng = np.random.default_rng(11)
    sigma = 0.004
    f_line = 125 * fs / L                       # on a frequency bin
    # Hann-windowed periodogram: a sine of amplitude A peaks A²·L/(3·fs); the floor 2σ²/fs
    A = sigma * math.sqrt(6 * 10 ** 0.8 / L)

    def log(line: bool, motors: bool):
        cols = {"t": t}
        for c in ("gyro_x", "gyro_y", "gyro_z"):
            cols[c] = sigma * rng.standard_normal(n)
        for c, mean in (("acc_x", 0.0), ("acc_y", 0.0), ("acc_z", 9.81)):
            cols[c] = mean + 0.03 * rng.standard_normal(n)
        if line:
            cols["gyro_x"] = cols["gyro_x"] + A * np.sin(2 * np.pi * f_line * t)
        return make_record(cols, {"motors": motors})
    o = experiments_fit("imu-noise", [log(False, False), log(True, True)])
    d = o.diagnostics
    assert d["psd_threshold_db"] < 4.0
    assert d["psd_peaks_by_channel"]["gyro_x"] == pytest.approx([f_line], abs=fs / L)
    assert d["psd_line_excess_db"]["gyro_x"][0] == pytest.approx(8.0, abs=2.0)
    assert sum(len(v) for v in d["psd_peaks_by_channel"].values()) == 1


def experiments_fit(name, records):
    from heli_id import experiments

    return experiments.get(name).fit(records)


def _shifted(path, tmp_path, name, edit):
    """A copy of a virtual log with its columns changed by ``edit(columns)``."""
    from heli_id.io.load import load_records
    from heli_id.io.csv import write_csv

    rec = load_records(path)[0]
    cols = edit({k: np.array(v) for k, v in rec.columns.items()})
    out = tmp_path / name
    write_csv(out, cols, rec.meta)
    return str(out)


def test_flight_dynamics_says_a_gain_of_the_wrong_sign(qrig, tmp_path):
    """The elevation logged upside down about its operating point (another lab's sign
    convention): K2 comes out negative, and the run says that no rig has that, instead of
    writing it silently."""
    f = _shifted(qrig["files"]["flight.csv"], tmp_path, "flipped.csv",
                 lambda c: {**c, "elev": 2 * np.median(c["elev"]) - c["elev"]})
    o = run_experiment("flight-dynamics", [f], params=[qrig["truth_file"]])
    assert o.result.parameters["K2"].value < 0
    assert any(w.startswith("K2 = ") and "has the wrong sign (thrust lifts the arm)" in w
               for w in o.result.warnings), o.result.warnings
    ok = run_experiment("flight-dynamics", [qrig["files"]["flight.csv"]],
                        params=[qrig["truth_file"]])
    assert not any("wrong sign" in w or "negative damping" in w for w in ok.result.warnings)


def test_encoder_offset_of_a_still_encoder_carries_its_resolution(tmp_path):
    """An encoder that never moves (the arm on the table, a typed-in resting attitude): the
    standard error is the quantisation's q/√12 of a 4096-count encoder, not round-off."""
    from heli_id.io.csv import write_csv

    f = tmp_path / "rest.csv"
    write_csv(f, {"t": np.arange(40) * 0.005, "elev [deg]": np.full(40, -27.5)},
              {"rig": "q", "elev_rest": -0.479966})
    o = run_experiment("encoder-offset", [str(f)])
    p = o.result.parameters["e_offset"]
    assert p.stderr == pytest.approx(2 * math.pi / 4096 / math.sqrt(12), rel=1e-9)
    assert abs(p.value - (-0.479966 + math.radians(27.5))) < 1e-9


def test_elevation_dynamics_with_a_creeping_rest_elevation(qrig, qdynamics, tmp_path):
    """The logged elevation creeping up by 0.05°/s after lift-off, as a real rig's does: the
    oscillation is still followed closely, its frequency and damping are those of the log
    without the creep, and the creep is measured; every voltage's numbers are notes."""
    logs = sorted(glob.glob(os.path.join(qrig["dir"], "elev_*.csv")))

    def creep(c):
        return {**c, "elev": c["elev"] + math.radians(0.05) * np.clip(c["t"] - 1.4, 0, None)}
    crept = [_shifted(f, tmp_path, os.path.basename(f), creep) for f in logs]
    plain = qdynamics
    dyn = run_experiment("elevation-dynamics", crept, params=[qrig["truth_file"]])
    rows = dyn.result.diagnostics["per_voltage"]
    ref = {r["vs"]: r for r in plain.result.diagnostics["per_voltage"]}
    assert len(ref) >= 3 and set(ref) <= {r["vs"] for r in rows}
    for r in rows:
        r0 = ref.get(r["vs"])
        if r0 is None:       # a log that did not lift off without the creep
            continue
        assert r["fit_percent"] > 85, r
        assert r["omega_n"] == pytest.approx(r0["omega_n"], rel=2e-3)
        assert r["zeta"] == pytest.approx(r0["zeta"], rel=0.05)
        creep = r["centre_drift_deg_per_s"] - r0["centre_drift_deg_per_s"]
        assert creep == pytest.approx(0.05, rel=0.2)
    assert sum(n.startswith("Vs = ") for n in dyn.result.notes) == len(rows)


def test_elevation_static_carries_the_encoder_offsets_uncertainty(qrig, tmp_path):
    """Every settled elevation moves with e_offset: the balance's parameters carry its
    standard error (the accelerometer's bias in it makes V_s0 and V_dz uncertain by more
    than the fit alone says), and the truth lies within them."""
    files, t = qrig["files"], qrig["truth"]
    off = run_experiment("encoder-offset", [files["rest.csv"]])
    off.params.write(tmp_path / "off.toml")
    steps = [files[f"elev_{k}.csv"] for k in (27, 32, 37, 42)]
    r = run_experiment("elevation-static", steps, params=[str(tmp_path / "off.toml")]).result
    alone = r.diagnostics["stderr_fit_only"]
    for k, rel in (("V_s0", 0.05), ("V_dz", 0.3)):   # a dead band of 0.45 V, σ about 0.12 V
        p = r.parameters[k]
        assert p.stderr > 10 * alone[k], (k, p.stderr, alone[k])
        assert abs(p.value - t[k]) <= min(3 * p.stderr, rel * t[k]), (k, p.value, p.stderr, t[k])


def test_elevation_static_says_a_wrong_sign_and_help_says_per_motor(qrig, runner):
    """A geometry whose counterweight outweighs the motors gives a negative K_f: said; the help
    says m_p is the mass of one motor."""
    from heli_id.cli import cli

    logs = sorted(glob.glob(os.path.join(qrig["dir"], "elev_*.csv")))
    ok = run_experiment("elevation-static", logs, params=[qrig["truth_file"]])
    assert ok.result.parameters["K_f"].value > 0
    assert not any("wrong sign" in w for w in ok.result.warnings)
    g = quanser.COURSE_GEOMETRY
    light = 0.95 * g["m_c"] * g["l_c"] / (2 * g["l_h"])       # the motors 5 % too light
    bad = run_experiment("elevation-static", logs, params=[qrig["truth_file"]],
                         sets={**g, "m_p": light})
    assert bad.result.parameters["K_f"].value < 0
    assert any("has the wrong sign" in w and "ONE motor" in w for w in bad.result.warnings)
    text = runner.invoke(cli, ["fit", "elevation-static", "--help"], terminal_width=100).output
    assert "mass of ONE motor" in " ".join(text.split())
