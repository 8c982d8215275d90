"""Defaults that must not destroy work or mislead (issue: honest numbers and safe defaults):
inputs never overwritten, unit mistakes refused with the likely cause, rig mix-ups refused,
extra files and unread --set keys refused, HDF5 runs chosen explicitly."""

from __future__ import annotations

import json

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.errors import InputError
from heli_id.workflows.runner import run_experiment

from conftest import write


def _one_error_line(res):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 1 and len(lines) == 1 and lines[0].startswith("heli-id: error: "), \
        (res.exit_code, res.stderr)
    return lines[0]


@pytest.mark.parametrize("flag", ["-o", "--report"])
def test_an_output_naming_an_input_is_refused(rig, runner, tmp_path, flag):
    data = tmp_path / "calibration.csv"
    data.write_bytes(open(rig["files"]["calibration.csv"], "rb").read())
    before = data.read_bytes()
    res = runner.invoke(cli, ["fit", "sensor-calibration", str(data), flag, str(data)])
    line = _one_error_line(res)
    assert "would overwrite the input" in line
    assert data.read_bytes() == before


def test_an_output_naming_a_parameter_file_is_refused(rig, runner, tmp_path):
    cal = tmp_path / "cal.toml"
    assert runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"],
                               "-o", str(cal), "--no-report"]).exit_code == 0
    before = cal.read_bytes()
    res = runner.invoke(cli, ["fit", "gravity-torque", rig["files"]["gravity_torque.csv"],
                              "--params", str(cal), "-o", str(cal)])
    assert "would overwrite the input" in _one_error_line(res)
    assert cal.read_bytes() == before


def test_calibration_in_degrees_without_a_unit_is_refused(tmp_path):
    text = "axis,angle,y\n" + "".join(f"elev,{a},{a / 180:.6f}\n" for a in (-30, 0, 30, 60))
    p = write(tmp_path / "cal.csv", text)
    with pytest.raises(InputError, match=r"degrees\? name the column 'angle \[deg\]'"):
        run_experiment("sensor-calibration", [p])
    ok = write(tmp_path / "cal_deg.csv", text.replace("angle", "angle [deg]"))
    k = run_experiment("sensor-calibration", [ok]).result.parameters["k_elev"]
    assert k.value == pytest.approx(1 / np.pi, rel=1e-4)


def test_elevation_in_degrees_is_refused(tmp_path):
    t = np.arange(0, 20, 0.01)
    e = 20 * np.exp(-0.1 * t) * np.cos(3 * t)          # degrees, labelled as radians
    p = write(tmp_path / "release.csv", "t,u1,elev\n" + "".join(
        f"{a:.2f},0.3,{b:.5f}\n" for a, b in zip(t, e)))
    with pytest.raises(InputError, match=r"column 'elev' reaches 20 rad.*degrees\?"):
        run_experiment("body-dynamics", [p], params=[])


def test_time_in_milliseconds_is_refused(rig, tmp_path):
    lines = open(rig["files"]["body_dynamics_06.csv"]).read().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    rows = [ln.split(",") for ln in lines[head + 1:]]
    text = "\n".join(lines[:head + 1] + [",".join([f"{float(r[0]) * 1000:g}"] + r[1:])
                                         for r in rows])
    p = write(tmp_path / "ms.csv", text)
    with pytest.raises(InputError, match=r"sample time of 10 s .*milliseconds\? name the column "
                                         r"'t \[ms\]'"):
        run_experiment("body-dynamics", [p], params=[rig["files"]["truth.toml"]])


def test_a_mass_in_grams_is_refused_and_the_unit_form_accepted(rig, runner):
    f = rig["files"]
    res = runner.invoke(cli, ["fit", "motor-static", f["motor_static.csv"], "--params",
                              f["truth.toml"], "--set", "delta_m=100", "--no-report"])
    assert "--set delta_m = 100 reaches 100 kg" in _one_error_line(res)
    res = runner.invoke(cli, ["fit", "motor-static", f["motor_static.csv"], "--params",
                              f["truth.toml"], "--set", "delta_m [g]=100", "--no-report"])
    assert res.exit_code == 0, res.output


def test_a_set_key_nothing_reads_is_an_error(rig, runner, tmp_path):
    f = rig["files"]
    res = runner.invoke(cli, ["fit", "sensor-calibration", f["calibration.csv"], "--set",
                              "delta_m=0.01", "-o", str(tmp_path / "x.toml")])
    line = _one_error_line(res)
    assert "--set delta_m: sensor-calibration reads no metadata 'delta_m'" in line
    assert not (tmp_path / "x.toml").exists()
    # a column of that name wins over the metadata, and the message says so
    res = runner.invoke(cli, ["fit", "gravity-torque", f["gravity_torque.csv"], "--params",
                              f["truth.toml"], "--set", "delta_m=0.01", "--no-report"])
    assert "have a column 'delta_m', which is used instead" in _one_error_line(res)


@pytest.fixture(scope="module")
def quanser_x(tmp_path_factory):
    """A virtual Quanser of another rig id (seed 2), generated once for the tests below."""
    from heli_id.virtual import quanser

    return quanser.generate(tmp_path_factory.mktemp("quanser-x"), seed=2, rig_id="quanser-x")


def test_rig_mix_ups_are_refused(rig, quanser_x):
    q = quanser_x
    f = rig["files"]
    with pytest.raises(InputError, match="parameters of a quanser rig, but gravity-torque is a "
                                         "ce150 experiment"):
        run_experiment("gravity-torque", [f["gravity_torque.csv"]], params=[q["truth.toml"]])
    with pytest.raises(InputError, match="data of rig 'ce150-test', but the parameter files are "
                                         "of rig 'quanser-x'"):
        run_experiment("encoder-offset", [f["motor_dynamics.csv"]], params=[q["truth.toml"]])
    with pytest.raises(InputError, match="holds none of elev, pitch, travel .*: a record of "
                                         "rig 'ce150-test'"):
        from heli_id import api

        api.validate(q["truth.toml"], f["arx_prbs_validation.csv"])


def test_arx_is_of_no_rig_and_takes_any_rigs_parameters(quanser_x):
    q = quanser_x
    o = run_experiment("arx", [q["flight.csv"]], params=[q["truth.toml"]],
                       options={"input": "v_f", "output": "elev", "decimate": 5})
    assert o.params.rig_kind == "quanser" and o.params.rig_id == "quanser-x"


@pytest.mark.parametrize("name, files", [("encoder-offset", ["rest.csv", "rest.csv"]),
                                         ("hover", ["hover.csv", "hover.csv"]),
                                         ("kalman-tune", ["flight.csv", "flight.csv"])])
def test_one_record_experiments_refuse_extra_files(quanser_x, name, files):
    q = quanser_x
    with pytest.raises(InputError, match=f"{name}: give one .* \\(got 2"):
        run_experiment(name, [q[f] for f in files], params=[q["truth.toml"]])


def test_hdf5_runs_are_chosen_explicitly(rig, runner, tmp_path):
    import h5py

    from heli_id.io.load import load_records

    src = load_records(rig["files"]["calibration.csv"], categorical=("axis",))[0]
    path = tmp_path / "two.h5"
    with h5py.File(path, "w") as h:
        for run in ("monday", "tuesday"):
            g = h.create_group(run)
            g.attrs["rig"] = "ce150-test"
            g["axis"] = np.array(src.text["axis"], dtype="S4")
            g["angle"] = src.columns["angle"]
            g["y"] = src.columns["y"]
    both = load_records(path, run=["monday", "tuesday"], categorical=("axis",))
    assert [r.run for r in both] == ["monday", "tuesday"]
    res = runner.invoke(cli, ["fit", "sensor-calibration", str(path), "--run", "monday",
                              "--run", "tuesday", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["diagnostics"]["elev"]["n_points"] == 2 * 10
    # a one-record experiment and a file of several runs: the runs are listed, --run said
    rest = tmp_path / "rest.h5"
    with h5py.File(rest, "w") as h:
        for run in ("a", "b"):
            g = h.create_group(run)
            g["t"] = np.arange(20) * 0.01
            g["elev"] = np.zeros(20)
    res = runner.invoke(cli, ["fit", "encoder-offset", str(rest), "--set", "elev_rest=-0.5"])
    assert "holds 2 runs (a, b); encoder-offset takes one log at rest: pick it with --run" \
        in _one_error_line(res)
    res = runner.invoke(cli, ["fit", "encoder-offset", str(rest), "--run", "b", "--set",
                              "elev_rest=-0.5", "--no-report", "--json"])
    assert res.exit_code == 0, res.output


# ---------------------------------------------------------------- outputs (issue 28)
def _cal(rig, tmp_path, runner):
    cal = tmp_path / "cal.toml"
    assert runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"],
                               "-o", str(cal), "--no-report"]).exit_code == 0
    return cal


def test_linearize_writes_only_a_mat_file(rig, runner, tmp_path):
    cal = tmp_path / "rig.toml"
    cal.write_bytes(open(rig["files"]["truth.toml"], "rb").read())
    before = cal.read_bytes()
    res = runner.invoke(cli, ["model", "linearize", str(cal), "--typical", "-o", str(cal)])
    assert "would overwrite the input" in _one_error_line(res)
    assert cal.read_bytes() == before
    res = runner.invoke(cli, ["model", "linearize", str(cal), "--typical", "-o",
                              str(tmp_path / "lin.txt")])
    assert "give a name ending in .mat" in _one_error_line(res)
    assert not (tmp_path / "lin.txt").exists()
    res = runner.invoke(cli, ["model", "linearize", str(cal), "--typical", "-o",
                              str(tmp_path / "lin.mat")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "lin.mat").read_bytes()[:6] == b"MATLAB"


@pytest.mark.parametrize("cmd", [
    ["excite", "prbs", "--amplitude", "0.2", "--duration", "5", "--clock", "0.1"],
    ["fit", "sensor-calibration", "CAL"]])
def test_two_outputs_on_one_path_are_refused_before_any_work(rig, runner, tmp_path, cmd):
    cmd = [rig["files"]["calibration.csv"] if c == "CAL" else c for c in cmd]
    same = tmp_path / ("same.csv" if cmd[0] == "excite" else "same.toml")
    res = runner.invoke(cli, cmd + ["-o", str(same), "--report", str(same)])
    assert "name one file" in _one_error_line(res)
    assert list(tmp_path.iterdir()) == []


def test_a_read_only_output_is_refused_not_renamed_over(rig, runner, tmp_path):
    out = tmp_path / "ro.toml"
    out.write_text("keep me\n")
    out.chmod(0o444)
    res = runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"],
                              "-o", str(out), "--no-report"])
    assert "read-only: not replaced" in _one_error_line(res)
    assert out.read_text() == "keep me\n" and (out.stat().st_mode & 0o777) == 0o444


def test_every_output_location_is_checked_before_the_fit(rig, runner, tmp_path):
    ro = tmp_path / "rodir"
    ro.mkdir()
    ro.chmod(0o555)
    ok = tmp_path / "ok.pdf"
    try:
        res = runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"],
                                  "-o", str(ro / "out.toml"), "--report", str(ok)])
        assert "is not writable" in _one_error_line(res)
    finally:
        ro.chmod(0o755)
    assert not ok.exists() and list(ro.iterdir()) == []
    res = runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"],
                              "-o", str(tmp_path), "--no-report"])
    assert res.exit_code != 0 and not (tmp_path / "x").exists()


def test_an_output_in_a_missing_folder_is_refused(rig, runner, tmp_path):
    res = runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"],
                              "-o", str(tmp_path / "no/such/dir/a.toml"), "--no-report"])
    assert "no such folder" in _one_error_line(res)
    assert not (tmp_path / "no").exists()


def test_a_system_refusal_is_one_line(rig, runner, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    man = tmp_path / "m.toml"
    man.write_text('[rig]\nid = "r"\n[[run]]\nexperiment = "sensor-calibration"\n'
                   f'data = ["{rig["files"]["calibration.csv"]}"]\n')
    res = runner.invoke(cli, ["batch", str(man), "--out", str(blocker / "b")])
    line = _one_error_line(res)
    assert str(blocker) in line and "Traceback" not in res.output


# ---------------------------------------------------------------- upstream files (issue 28)
@pytest.mark.parametrize("new, message", [
    ('[parameters.tau_g]\nvalue = -0.0365\nunit = "N*m"', r"\[parameters.tau_g\] value -0.0365: "
                                                         "tau_g is positive"),
    ('[parameters.tau_g]\nvalue = nan\nunit = "N*m"', r"\[parameters.tau_g\] value nan is not a "
                                                      "finite number"),
    ('[parameters.tau_g]\nvalue = 0.0365\nunit = "kg"', r"\[parameters.tau_g\] unit 'kg': tau_g "
                                                        r"is in N\*m"),
    ('[parameters.tau_g]\nvalue = 0.0365\nstderr = -0.001\nunit = "N*m"',
     r"\[parameters.tau_g\] stderr -0.001: a standard error is zero or positive"),
])
def test_upstream_parameters_are_validated_for_every_command(rig, runner, tmp_path, new,
                                                             message):
    import re

    text = open(rig["files"]["truth.toml"]).read()
    start = text.index("[parameters.tau_g]")
    up = write(tmp_path / "up.toml", text[:start] + new + "\n" + text[text.index("experiment",
                                                                                   start):])
    out = tmp_path / "ms.toml"
    for cmd in (["fit", "motor-static", rig["files"]["motor_static.csv"], "--params", up,
                 "-o", str(out), "--no-report"],
                ["validate", up, rig["files"]["arx_prbs_validation.csv"], "--no-report"],
                ["params", "merge", up, "-o", str(tmp_path / "merged.toml")]):
        line = _one_error_line(runner.invoke(cli, cmd))
        assert up in line and re.search(message, line), (cmd, line)
    assert not out.exists() and not (tmp_path / "merged.toml").exists()


def test_an_infinite_stderr_is_carried_as_not_identifiable(rig, runner, tmp_path):
    import math

    from heli_id.io.params import read_params

    text = open(rig["files"]["truth.toml"]).read()
    start = text.index("[parameters.tau_g]")
    up = tmp_path / "up.toml"
    up.write_text(text[:start] + '[parameters.tau_g]\nvalue = 0.0365\nstderr = inf\n'
                  'unit = "N*m"\n' + text[text.index("experiment", start):])
    p = read_params(up).parameters["tau_g"]
    assert p.stderr == math.inf
    o = run_experiment("motor-static", [rig["files"]["motor_static.csv"]], params=[str(up)])
    o.params.write(tmp_path / "ms.toml")
    back = read_params(tmp_path / "ms.toml")
    assert back.parameters["tau_g"].stderr == math.inf          # written, not dropped
    # what motor-static derives from an unidentifiable tau_g is not exact either
    assert any(not math.isfinite(q.stderr or 0) for k, q in o.result.parameters.items())
    res = runner.invoke(cli, ["fit", "motor-static", rig["files"]["motor_static.csv"],
                              "--params", str(up), "--json", "--no-report"])
    assert res.exit_code == 0, res.output
    assert "inf" in [p["stderr"] for p in json.loads(res.stdout)["parameters"].values()]


@pytest.mark.parametrize("cmd", [["fit", "arx", "DATA", "--input", "u1", "--output", "y_elev"],
                                 ["fit", "motor-static", "MOTOR", "--params", "TRUTH"]])
def test_huge_values_are_refused_in_one_line(rig, runner, tmp_path, cmd):
    src = rig["files"]["arx_prbs_validation.csv" if "arx" in cmd else "motor_static.csv"]
    lines = open(src).read().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith(("t,", "u1,", "u,")) or
                (ln and not ln.startswith("#")))
    cells = lines[head + 5].split(",")
    cells[-1] = "1e300"
    lines[head + 5] = ",".join(cells)
    p = write(tmp_path / "huge.csv", "\n".join(lines) + "\n")
    cmd = [{"DATA": p, "MOTOR": p, "TRUTH": rig["files"]["truth.toml"]}.get(c, c) for c in cmd]
    res = runner.invoke(cli, cmd + ["--no-report"])
    line = _one_error_line(res)
    assert f"line {head + 6}" in line and "too large" in line


def test_convert_names_every_column_left_out(runner, tmp_path):
    import h5py
    import scipy.io as sio

    t = np.arange(3000) * 0.01
    sio.savemat(tmp_path / "a.mat", {"t": t, "y_elev": np.sin(t), "u1": np.zeros(50)})
    with h5py.File(tmp_path / "b.h5", "w") as h:
        h["t"] = t
        h["y_elev"] = np.sin(t)
        h["u1"] = np.zeros((3000, 2))
    for src, why in (("a.mat", "u1 (" + str(tmp_path / "a.mat") + ": 50 samples, t has 3000)"),
                     ("b.h5", "u1 (" + str(tmp_path / "b.h5") + ": 2-D, shape (3000, 2)")):
        res = runner.invoke(cli, ["convert", str(tmp_path / src), "-o",
                                  str(tmp_path / f"{src}.csv")])
        assert res.exit_code == 0, res.output
        assert "left out of" in res.stderr and why in res.stderr, res.stderr


def test_convert_reads_one_run_of_a_multi_run_hdf5_file(runner, tmp_path):
    """--run NAME (spelt as fit's) picks the run of an HDF5 file holding several; without it
    the refusal lists the runs and says how to choose; a --run with no HDF5 source is refused."""
    import h5py

    from heli_id import api
    from heli_id.io.csv import load_csv

    t = np.arange(200) * 0.01
    with h5py.File(tmp_path / "ab.h5", "w") as h:
        for name, k in (("a", 1.0), ("b", 2.0)):
            h[f"{name}/t"] = t
            h[f"{name}/y_elev"] = k * np.sin(t)
    out = tmp_path / "b.csv"
    res = runner.invoke(cli, ["convert", str(tmp_path / "ab.h5"), "--run", "b", "-o", str(out)])
    assert res.exit_code == 0, res.output + res.stderr
    rec = load_csv(str(out))
    np.testing.assert_allclose(rec.signal("y_elev"), 2.0 * np.sin(t), rtol=1e-6, atol=1e-12)
    assert rec.meta["source"].endswith("--run b")
    assert api.convert([str(tmp_path / "ab.h5")], run="a").columns["y_elev [MU]"][1] == \
        pytest.approx(np.sin(0.01), rel=1e-12)
    res = runner.invoke(cli, ["convert", str(tmp_path / "ab.h5"), "-o", str(tmp_path / "x.csv")])
    assert "holds 2 runs (a, b)" in _one_error_line(res) and "--run NAME" in res.stderr
    write(tmp_path / "c.csv", "t,y_elev\n0,1\n0.01,2\n0.02,3\n")
    res = runner.invoke(cli, ["convert", str(tmp_path / "c.csv"), "--run", "a", "-o",
                              str(tmp_path / "y.csv")])
    assert "none of the sources is an HDF5 file" in _one_error_line(res)
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "y.csv").exists()
    # beside a file whose root is its only run, --run picks among the other's runs only
    with h5py.File(tmp_path / "one.h5", "w") as h:
        h["t"] = t
        h["u1"] = np.cos(t)
    res = runner.invoke(cli, ["convert", str(tmp_path / "ab.h5"), str(tmp_path / "one.h5"),
                              "--run", "b", "-o", str(tmp_path / "z.csv")])
    assert res.exit_code == 0, res.output + res.stderr
    z = load_csv(str(tmp_path / "z.csv"))
    np.testing.assert_allclose(z.signal("y_elev"), 2.0 * np.sin(t), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(z.signal("u1"), np.cos(t), rtol=1e-6, atol=1e-12)
    # a missing source is named as missing, before what --run needs
    res = runner.invoke(cli, ["convert", str(tmp_path / "none.h5"), "--run", "a", "-o",
                              str(tmp_path / "w.csv")])
    assert f"{tmp_path / 'none.h5'}: no such file" in _one_error_line(res)


def test_simulate_writes_only_a_csv(rig, runner, tmp_path):
    res = runner.invoke(cli, ["simulate", rig["files"]["truth.toml"],
                              rig["files"]["arx_prbs_validation.csv"], "--typical", "-o",
                              str(tmp_path / "out.toml")])
    assert "give a name ending in .csv" in _one_error_line(res)
    assert not (tmp_path / "out.toml").exists()
