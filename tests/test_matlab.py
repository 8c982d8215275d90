"""MATLAB .mat logs: every layout in v5 (scipy.io.savemat) and v7.3 (HDF5 in MATLAB's layout,
tests/matwriter.py), recognised by the header whatever the file's name; the refusals; convert;
the real Simulink and QUARC files (skipped without them)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio

from heli_id.cli import cli
from heli_id.errors import InputError
from heli_id.io.load import load_records

from matwriter import MatString, write_v73

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "real" / "matlab-logs"
real = pytest.mark.skipif(not REAL.exists(), reason="../shared/real/matlab-logs absent")

T = np.arange(200) * 0.01
U = np.where(T > 0.5, 0.3, 0.1)
Y = -0.4 + 0.2 * np.tanh(T)


def _write(path, variables, v73: bool):
    if v73:
        write_v73(str(path), variables)
    else:
        sio.savemat(str(path), variables)
    return str(path)


def simulink(v73):
    sig = {"values": np.column_stack([U, Y]), "dimensions": 2.0}
    if v73:
        sig["label"] = ["u1", "y_elev"]
    else:
        sig["label"] = np.array(["u1", "y_elev"], dtype=object)
    return {"logs": {"time": T[:, None], "signals": sig, "blockName": "rig/To Workspace"}}


@pytest.mark.parametrize("v73", [False, True], ids=["v5", "v7.3"])
def test_separate_vectors(tmp_path, v73):
    p = _write(tmp_path / "vectors.dat", {"t": T, "u1": U, "y_elev": Y, "delta_m": 0.02,
                                          "rig": "ce150-m"}, v73)
    (r,) = load_records(p)
    np.testing.assert_allclose(r.signal("u1"), U)
    np.testing.assert_allclose(r.signal("t"), T)
    assert r.meta["delta_m"] == 0.02 and r.meta["rig"] == "ce150-m"
    assert r.meta["mat_layout"].startswith("MAT v7.3" if v73 else "MAT v5")


@pytest.mark.parametrize("v73", [False, True], ids=["v5", "v7.3"])
def test_structure_with_time_named_by_labels_or_columns(tmp_path, v73):
    p = _write(tmp_path / "logs.mat", simulink(v73), v73)
    (r,) = load_records(p)
    assert r.meta["mat_columns_named_by"] == "labels"
    np.testing.assert_allclose(r.signal("y_elev"), Y)
    (r,) = load_records(p, columns="u2,azim [deg]")
    np.testing.assert_allclose(r.signal("azim"), np.radians(Y))
    assert r.unit("azim") == "rad"


@pytest.mark.parametrize("v73", [False, True], ids=["v5", "v7.3"])
@pytest.mark.parametrize("rows", [True, False], ids=["time in row 0", "time in column 0"])
def test_matrix_with_time_in_row_or_column_zero(tmp_path, v73, rows):
    M = np.vstack([T, U, 5 * U, Y])
    p = _write(tmp_path / "quarc.mat", {"ScopeData": M if rows else M.T}, v73)
    (r,) = load_records(p, columns="t,u1,-,elev [deg]")
    assert sorted(r.columns) == ["elev", "t", "u1"]
    np.testing.assert_allclose(r.signal("elev"), np.radians(Y))
    np.testing.assert_allclose(r.signal("u1"), U)


def test_several_variables_need_var(tmp_path):
    p = _write(tmp_path / "two.mat", {"A": np.vstack([T, U]), "B": np.vstack([T, Y])}, False)
    with pytest.raises(InputError, match=r"several variables could be the log: A \(double "
                                         r"2×200\), B \(double 2×200\); pick one with --var NAME"):
        load_records(p, columns="t,u1")
    (r,) = load_records(p, columns="t,y_elev", var="B")
    np.testing.assert_allclose(r.signal("y_elev"), Y)


@pytest.mark.parametrize("v73", [False, True], ids=["v5", "v7.3"])
def test_refusals_in_one_line(tmp_path, v73):
    def msg(variables, **kw):
        p = _write(tmp_path / f"bad{len(os.listdir(tmp_path))}.mat", variables, v73)
        with pytest.raises(InputError) as e:
            load_records(p, **kw)
        text = str(e.value)
        assert "\n" not in text and text.startswith(p + ": ")
        return text
    assert "no numeric variable" in msg({"name": "hello"})
    assert "has no field 'time'" in msg({"logs": {"signals": {"values": np.ones((3, 2))}}})
    assert "--columns names 3 column(s)" in msg({"M": np.vstack([T, U])}, columns="t,a,b")
    bad_t = T.copy()
    bad_t[50] = bad_t[49]
    assert "time is not strictly increasing at sample 50" in msg({"M": np.vstack([bad_t, U])},
                                                                 columns="t,u1")
    if v73:
        assert "is a MATLAB cell array" in msg({"t": ["a", "b"]})
        assert "variable 't' is MATLAB char text" in msg({"t": "abcdefgh", "u1": U})
        assert "no numeric variable (variables: log (char 2×3))" in msg(
            {"log": np.array(["abc", "def"])})
        assert "variable 't' is a MATLAB string array" in msg({"t": MatString("abc"), "u1": U})


def test_columns_on_a_csv_are_refused(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("t,u1\n0,0\n1,1\n")
    with pytest.raises(InputError, match="--columns and --var are for MATLAB .mat files"):
        load_records(p, columns="t,u1")


def test_fit_reads_mat_as_its_csv_twin(tmp_path, runner):
    """Whatever the format, the same numbers: a tf fit on a v7.3 structure and on the CSV
    that convert writes from it."""
    rng = np.random.default_rng(0)
    t = np.arange(600) * 0.05
    u = np.repeat(np.sign(rng.standard_normal(60)), 10)
    from scipy.signal import cont2discrete, dlsim, tf2ss

    sysd = cont2discrete(tf2ss([2.0], [1.0, 0.8, 4.0]), 0.05, method="zoh")
    y = dlsim(sysd, u)[1].ravel() + 0.01 * rng.standard_normal(600)
    p = _write(tmp_path / "step.mat", {"run": {"time": t[:, None],
                                               "signals": {"values": np.column_stack([u, y])}}},
               True)
    csv = tmp_path / "step.csv"
    res = runner.invoke(cli, ["convert", f"{p}:u1,y_elev", "-o", str(csv)])
    assert res.exit_code == 0, res.output
    mat_rec = load_records(p, columns="u1,y_elev")[0]
    csv_rec = load_records(str(csv))[0]
    for name in ("t", "u1", "y_elev"):           # every double read back exactly
        assert np.array_equal(mat_rec.columns[name], csv_rec.columns[name]), name
    out, cond = {}, {}
    for src, extra in ((p, ["--columns", "u1,y_elev"]), (str(csv), [])):
        res = runner.invoke(cli, ["fit", "tf", src, *extra, "--poles", "2", "--json",
                                  "--no-report"])
        assert res.exit_code == 0, res.output
        doc = json.loads(res.stdout)
        out[src] = doc["parameters"]
        cond[src] = doc["diagnostics"]["outputs"]["y_elev"]["condition"]
    # the same data: the fits differ only by rounding (BLAS summation order), amplified by
    # the scaled Jacobian's condition number; a margin of 1e4 over eps for the search's steps
    rel = max(cond.values()) * 1e4 * np.finfo(float).eps
    for k, v in out[p].items():
        assert v["value"] == pytest.approx(out[str(csv)][k]["value"], rel=rel, abs=1e-300)
        assert v["stderr"] == pytest.approx(out[str(csv)][k]["stderr"], rel=max(rel, 1e-6))


@real
def test_real_simulink_structure_read_as_its_csv_twin(tmp_path, runner):
    src = REAL / "tras_rotor_azimuth_step.mat"
    cols = "omega_t [rpm],omega_m [rpm],u"
    (r,) = load_records(src, columns=cols)
    assert r.n == 1001 and r.meta["mat_layout"].startswith("MAT v7, struct")
    np.testing.assert_allclose(np.diff(r.signal("t")), 0.01)
    assert r.unit("omega_m") == "rad/s"
    twin = tmp_path / "tras.csv"
    assert runner.invoke(cli, ["convert", f"{src}:{cols}", "-o", str(twin)]).exit_code == 0
    (c,) = load_records(twin)
    for k in ("t", "omega_t", "omega_m", "u"):
        np.testing.assert_allclose(c.signal(k), r.signal(k), rtol=1e-10)
    # the same fit from either: the main-rotor speed against time as a first-order response
    fits = []
    for path, extra in ((str(src), ["--columns", cols]), (str(twin), [])):
        res = runner.invoke(cli, ["fit", "arx", path, *extra, "--input", "omega_t", "--output",
                                  "omega_m", "--na", "1", "--nb", "1", "--decimate", "2",
                                  "--json", "--no-report"])
        assert res.exit_code == 0, res.output
        fits.append(json.loads(res.stdout)["parameters"])
    for k, v in fits[0].items():
        assert v["value"] == pytest.approx(fits[1][k]["value"], rel=1e-9)


@real
def test_real_quarc_matrices_joined_by_convert(tmp_path, runner):
    out = tmp_path / "aero.h5"
    res = runner.invoke(cli, ["convert", f"{REAL / 'aero_input_torque_quarc.mat'}:t,tau_1,-",
                              f"{REAL / 'aero_theta_dot_quarc.mat'}:t,-,-,pitch_rate [rad/s]",
                              "--set", "rig=aero-1", "-o", str(out)])
    assert res.exit_code == 0, res.output
    (r,) = load_records(out)
    assert r.n == 30001 and set(r.columns) == {"t", "tau_1", "pitch_rate"}
    assert r.meta["rig"] == "aero-1"
    np.testing.assert_allclose(np.diff(r.signal("t")), 1e-3, rtol=1e-6)
    res = runner.invoke(cli, ["convert", str(REAL / "aero_input_torque_quarc.mat") + ":t,a,b",
                              str(REAL / "tras_rotor_azimuth_step.mat") + ":x,y,z", "-o",
                              str(tmp_path / "x.csv")])
    assert res.exit_code == 1 and "time vectors differ" in res.stderr
    assert not (tmp_path / "x.csv").exists()
