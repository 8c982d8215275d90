"""Validation records of the generic fits and ``heli-id validate`` on every model kind, against
records simulated with a known truth (scipy: cont2discrete/dlsim for transfer functions,
solve_ivp for the tank): a known dead time said and recovered, a windowed validation equal to
that of a cut copy, the ``fit`` initial-state rule continuing the estimation simulation, a slow
nonlinear process with output saturation (Ts = 4 s, written units) fitted through a model file
and validated from the estimation's initial state; the generic methods' column and unit rules."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.errors import InputError
from heli_id.io.csv import write_csv
from heli_id.workflows.runner import run_experiment

from conftest import within, write

NUM, DEN = [0.5, 2.0], [1.0, 0.8, 4.0]       # (0.5 s + 2)/(s² + 0.8 s + 4)
T = 0.05


def tf_record(seed: int, n: int = 800, delay: int = 0, x0=(0.0, 0.0), noise: float = 0.02):
    """(t, u, y, noise-free y) of NUM/DEN (ZOH, scipy's realisation started at x0) for a held
    random binary input delayed by ``delay`` samples."""
    from scipy.signal import cont2discrete, dlsim, tf2ss

    rng = np.random.default_rng(seed)
    u = np.repeat(np.sign(rng.standard_normal(n // 10 + 1)), 10)[:n]
    Ad, Bd, Cd, Dd, _ = cont2discrete(tf2ss(NUM, DEN), T, method="zoh")
    _, y, _ = dlsim((Ad, Bd, Cd, Dd, T), np.r_[np.zeros(delay), u[:n - delay]],
                    x0=np.asarray(x0, float))
    y = y.ravel()
    return np.arange(n) * T, u, y + noise * rng.standard_normal(n), y


def tf_csv(path, t, u, y) -> str:
    write_csv(path, {"t [s]": t, "u [V]": u, "y [V]": y})
    return os.fspath(path)


TF = {"input": "u", "output": "y", "poles": 2, "zeros": 1}


def test_a_known_dead_time_is_said_and_recovered(tmp_path):
    """A record pair with a 0.35 s dead time: the model without one leaves it in the
    residuals (the hint names --delay estimate and the lag); with --delay estimate the delay
    comes back within its standard error and the next record is followed better."""
    est = tf_csv(tmp_path / "est.csv", *tf_record(4, delay=7)[:3])
    val = tf_csv(tmp_path / "val.csv", *tf_record(5, delay=7)[:3])
    opts = {**TF, "x0": "zero", "offset": "none", "validate": [val]}
    plain = run_experiment("tf", [est], options=opts).result
    lag = plain.diagnostics["residual_input_lag_s"]
    assert 0.2 <= lag <= 0.5, lag
    (hint,) = [w for w in plain.warnings if "dead time" in w]
    assert "--delay estimate" in hint and f"{lag:.4g} s earlier" in hint
    fixed = run_experiment("tf", [est], options={**opts, "delay": "estimate"}).result
    p = fixed.parameters["delay"]
    assert within(p.value, 7 * T, p.stderr, k=3, rel=0.05), p
    assert "residual_input_lag_s" not in fixed.diagnostics
    assert not any("dead time" in w for w in fixed.warnings)
    v0, v1 = plain.diagnostics["validation"][0], fixed.diagnostics["validation"][0]
    assert v1["fit_percent"] > max(95, v0["fit_percent"] + 2)
    # the residuals of the right model are at the noise: RMSE 0.02 V as simulated
    assert v1["rmse"] == pytest.approx(0.02, rel=0.15)


def test_arx_says_a_dead_time_past_its_nk(tmp_path):
    rng = np.random.default_rng(3)
    n = 2000
    u = np.repeat(np.sign(rng.standard_normal(n // 8 + 1)), 8)[:n]
    e, y = 0.02 * rng.standard_normal(n), np.zeros(n)
    for k in range(6, n):                       # y(k) = 0.7 y(k−1) + 0.5 u(k−6) + e(k)
        y[k] = 0.7 * y[k - 1] + 0.5 * u[k - 6] + e[k]
    path = tmp_path / "arx.csv"
    write_csv(path, {"t [s]": np.arange(n) * 0.1, "u [V]": u, "y [V]": y})
    r = run_experiment("arx", [str(path)], options={"input": "u", "output": "y", "na": "1",
                                                   "nb": "1", "nk": "1", "decimate": "1"}).result
    assert r.diagnostics["residual_input_lag_s"]["y"] == pytest.approx(0.6, abs=0.15)
    assert any("raise --nk" in w for w in r.warnings)
    ok = run_experiment("arx", [str(path)], options={"input": "u", "output": "y", "na": "1",
                                                    "nb": "1", "nk": "6", "decimate": "1"}).result
    assert "residual_input_lag_s" not in ok.diagnostics
    for k, v in (("arx_y_a1", -0.7), ("arx_y_b1_u", 0.5)):
        p = ok.parameters[k]
        assert within(p.value, v, p.stderr, 4, 0.02), (k, p)


def test_windowed_validation_equals_validation_of_a_cut_copy(tmp_path):
    t, u, y, _ = tf_record(6, n=1200, x0=(0.2, 0.0))
    est = tf_csv(tmp_path / "est.csv", *tf_record(7, x0=(0.2, 0.0))[:3])
    whole = tf_csv(tmp_path / "whole.csv", t, u, y)
    keep = (t >= 12.0) & (t <= 47.0)
    cut = tf_csv(tmp_path / "cut.csv", t[keep], u[keep], y[keep])
    for mode in ("estimate", "zero", "fit"):
        r = run_experiment("tf", [est], options={
            **TF, "validate": [whole, cut], "validate_t_start": 12.0, "validate_t_end": 47.0,
            "validate_x0": mode}).result
        a, b = r.diagnostics["validation"]
        assert a["file"] == whole and b["file"] == cut and a["x0"] == b["x0"] == mode
        assert a["window"] == pytest.approx([12.0, 47.0]) == b["window"]
        assert a["fit_percent"] == pytest.approx(b["fit_percent"], abs=1e-9)
        assert a["rmse"] == pytest.approx(b["rmse"], rel=1e-9)
    # the fit's own window applies to the validation records when none is given for them
    r = run_experiment("tf", [est], options={**TF, "t_start": 12.0, "t_end": 47.0,
                                             "validate": [whole]}).result
    assert r.diagnostics["validation"][0]["window"] == pytest.approx([12.0, 47.0])
    assert r.diagnostics["validation"][0]["fit_percent"] == pytest.approx(
        run_experiment("tf", [est], options={**TF, "t_start": 12.0, "t_end": 47.0,
                                             "validate": [cut]}).result
        .diagnostics["validation"][0]["fit_percent"], abs=1e-9)


def test_the_fit_initial_state_continues_the_estimation_simulation(tmp_path):
    """Estimation on the first 600 samples of a record started at x0 ≠ 0; validated with
    --validate-x0 fit on the estimation record itself it gives the estimation fit % exactly,
    and on the whole record (the same start, 600 samples more) the simulation continues the
    noise-free truth; from rest the start is missed."""
    t, u, y, clean = tf_record(8, n=1200, x0=(0.6, -0.3))
    est = tf_csv(tmp_path / "est.csv", t[:600], u[:600], y[:600])
    whole = tf_csv(tmp_path / "whole.csv", t, u, y)
    r = run_experiment("tf", [est], options={**TF, "validate": [est, whole],
                                             "validate_x0": "fit"}).result
    same, longer = r.diagnostics["validation"]
    assert same["fit_percent"] == pytest.approx(r.diagnostics["fit_percent"], abs=1e-8)
    fig = next(f for f in r.figures if f.name.endswith("validation_whole_csv"))
    yhat = np.asarray(fig.series[1].y)
    spread = np.ptp(clean)
    assert np.max(np.abs(yhat - clean)) < 0.03 * spread          # noise: 0.02 V on ~2.5 V
    assert np.max(np.abs(yhat[:50] - clean[:50])) < 0.03 * spread
    zero = run_experiment("tf", [est], options={**TF, "validate": [whole],
                                                "validate_x0": "zero"}).result
    yz = np.asarray(next(f for f in zero.figures if "validation_whole" in f.name).series[1].y)
    assert np.max(np.abs(yz[:50] - clean[:50])) > 0.2 * spread
    assert zero.diagnostics["validation"][0]["fit_percent"] < longer["fit_percent"]


def test_validate_command_takes_tf_and_arx_files(runner, tmp_path):
    """heli-id validate on a fit tf and a fit arx parameter file gives the fit's own
    validation records (same numbers), for every --x0 of a transfer function; repeated
    --validate lists every record, in order."""
    est = tf_csv(tmp_path / "est.csv", *tf_record(9, x0=(0.4, 0.0))[:3])
    v1 = tf_csv(tmp_path / "v1.csv", *tf_record(10, x0=(0.4, 0.0))[:3])
    v2 = tf_csv(tmp_path / "v2.csv", *tf_record(11, x0=(-0.4, 0.0))[:3])
    out = tmp_path / "m.toml"
    res = runner.invoke(cli, ["fit", "tf", est, "--input", "u", "--output", "y", "--poles", "2",
                              "--zeros", "1", "--validate", v1, "--validate", v2, "-o", str(out),
                              "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    fit = json.loads(res.stdout)["diagnostics"]["validation"]
    assert [v["file"] for v in fit] == [v1, v2] and all(v["x0"] == "estimate" for v in fit)
    res = runner.invoke(cli, ["validate", str(out), v1, v2, "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["experiment"] == "validate"
    for a, b in zip(doc["diagnostics"]["validation"], fit):
        assert a["file"] == b["file"] and a["fit_percent"] == pytest.approx(b["fit_percent"],
                                                                            abs=1e-9)
    for mode in ("fit", "zero"):
        res = runner.invoke(cli, ["fit", "tf", est, "--input", "u", "--output", "y", "--poles",
                                  "2", "--zeros", "1", "--validate", v1, "--validate-x0", mode,
                                  "--no-report", "--json"])
        want = json.loads(res.stdout)["diagnostics"]["validation"][0]
        res = runner.invoke(cli, ["validate", str(out), v1, "--x0", mode, "--json"])
        got = json.loads(res.stdout)["diagnostics"]["validation"][0]
        assert got["x0"] == mode and got["fit_percent"] == pytest.approx(want["fit_percent"],
                                                                         abs=1e-9)
    res = runner.invoke(cli, ["validate", str(out), v1, "--t-start", "5", "--t-end", "30"])
    assert res.exit_code == 0 and "validation on " in res.output and "[5 s, 30 s]" in res.output
    res = runner.invoke(cli, ["validate", str(out), v1, "--x0", "data"])
    assert res.exit_code == 1
    assert "the states of a transfer function are not signals" in res.stderr
    arx = tmp_path / "arx.toml"
    res = runner.invoke(cli, ["fit", "arx", est, "--input", "u", "--output", "y", "--validate",
                              v1, "-o", str(arx), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    want = json.loads(res.stdout)["diagnostics"]["validation"][0]
    res = runner.invoke(cli, ["validate", str(arx), v1, "--json"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)["diagnostics"]["validation"][0]
    assert got["x0"] == "data" and got["fit_percent"] == pytest.approx(want["fit_percent"],
                                                                       abs=1e-9)


# ------------------------------------------------------------------ a slow process
TANK = '''
import casadi as ca

# two cascaded tanks (levels in V of the level sensors); the sensor of the lower tank
# saturates at y_max; the pump gain k4 is calibrated (held)
STATES = ["h1", "h2"]
STATE_UNITS = ["V", "V"]
INPUTS = ["u"]
OUTPUTS = ["y"]
PARAMETERS = {
    "k1": {"value": 0.1, "lower": 0.0, "unit": "V^0.5/s"},
    "k2": {"value": 0.1, "lower": 0.0, "unit": "V^0.5/s"},
    "k3": {"value": 0.1, "lower": 0.0, "unit": "V^0.5/s"},
    "k4": {"value": 0.04, "fixed": True, "unit": "1/s"},
    "y_max": {"value": 10.0, "fixed": True, "unit": "V"},
}

def _root(h):
    return ca.sqrt(ca.fmax(h, 0) + 1e-3)

def ode(x, u, p):
    return ca.vertcat(-p["k1"] * _root(x[0]) + p["k4"] * u[0],
                      p["k2"] * _root(x[0]) - p["k3"] * _root(x[1]))

def output(x, u, p):
    return ca.vertcat(ca.fmin(x[1], p["y_max"]))
'''
TANK_TRUTH = {"k1": 0.05, "k2": 0.045, "k3": 0.04}
TANK_X0 = (4.0, 7.0)


def tank_record(seed, n=800, Ts=4.0, noise=0.03):
    """The tanks by scipy's adaptive integrator, input held over each 4 s sample, from
    TANK_X0 (the same unknown state for every record, as a benchmark's rule has it)."""
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(1.5, 4.5, n // 30 + 1), 30)[:n]
    k1, k2, k3 = (TANK_TRUTH[k] for k in ("k1", "k2", "k3"))
    k4 = 0.04

    def root(h):
        return np.sqrt(max(h, 0.0) + 1e-3)
    x, X = np.array(TANK_X0, float), np.zeros((n, 2))
    for k in range(n):
        X[k] = x
        if k + 1 < n:
            x = solve_ivp(lambda t, s: [-k1 * root(s[0]) + k4 * u[k],
                                        k2 * root(s[0]) - k3 * root(s[1])],
                          (0, Ts), x, rtol=1e-10, atol=1e-12).y[:, -1]
    y = np.minimum(X[:, 1], 10.0)
    return {"t [s]": np.arange(n) * Ts, "u [V]": u, "y [V]": y + noise * rng.standard_normal(n)}


@pytest.fixture(scope="module")
def tanks(tmp_path_factory):
    d = tmp_path_factory.mktemp("tanks")
    files = {"model": write(d / "tanks.py", TANK)}
    for name, seed in (("est", 1), ("val", 2)):
        cols = tank_record(seed)
        write_csv(d / f"{name}.csv", cols)
        files[name] = os.fspath(d / f"{name}.csv")
        files[f"{name}_saturated"] = float(np.mean(cols["y [V]"] > 9.9))
    files["dir"] = d
    return files


def test_a_slow_saturating_process_fits_through_a_model_file(tanks, runner, tmp_path):
    """Ts = 4 s, columns t [s], u [V], y [V], the level sensor saturated part of the time:
    the truth within its errors, validated from the estimation's fitted initial state
    (--validate-x0 fit) at the noise level; heli-id validate gives the same from the file,
    which records its model (a changed model file is refused unless --model is given). From
    a start of 0.03 for every k the engine stops at a second optimum (fit 97.93 % against
    98.02 %, k2 and k3 swapped roles): the start here is 0.1, a rough guess from above."""
    assert tanks["est_saturated"] > 0.03 and tanks["val_saturated"] > 0.03
    out, model = tmp_path / "tanks.toml", shutil.copy(tanks["model"], tmp_path / "tanks.py")
    res = runner.invoke(cli, ["fit", "greybox", tanks["est"], "--model", str(model),
                              "--validate", tanks["val"], "--validate-x0", "fit", "-o", str(out),
                              "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    for k, v in TANK_TRUTH.items():
        p = doc["parameters"][k]
        assert within(p["value"], v, p["stderr"], k=4, rel=0.03), (k, p)
    x0 = doc["matrices"]["x0"]["value"]
    assert x0[1] == pytest.approx(TANK_X0[1], abs=0.05) and x0[0] == pytest.approx(TANK_X0[0],
                                                                                   rel=0.05)
    (v,) = doc["diagnostics"]["validation"]
    assert v["x0"] == "fit" and v["window"] == [0.0, 3196.0]
    assert v["rmse"]["y"] == pytest.approx(0.03, rel=0.15)             # the sensor noise
    assert v["fit_percent"]["y"] > 97
    assert not any("sample time" in w or "milliseconds" in w for w in doc["warnings"])
    res = runner.invoke(cli, ["validate", str(out), tanks["val"], "--x0", "fit", "--json"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)["diagnostics"]["validation"][0]
    assert got["fit_percent"]["y"] == pytest.approx(v["fit_percent"]["y"], abs=1e-6)
    zero = runner.invoke(cli, ["validate", str(out), tanks["val"], "--x0", "zero", "--json"])
    assert json.loads(zero.stdout)["diagnostics"]["validation"][0]["fit_percent"]["y"] < \
        v["fit_percent"]["y"] - 1
    # the file records its model relative to itself: moved together, they still go together
    moved = tmp_path / "moved"
    moved.mkdir()
    shutil.copy(out, moved / "tanks.toml")
    shutil.copy(model, moved / "tanks.py")
    os.remove(model)
    assert runner.invoke(cli, ["validate", str(moved / "tanks.toml"), tanks["val"]]).exit_code == 0
    with open(moved / "tanks.py", "a") as fh:
        fh.write("\n# edited\n")
    res = runner.invoke(cli, ["validate", str(moved / "tanks.toml"), tanks["val"]])
    assert res.exit_code == 1 and "changed since the fit" in res.stderr and "--model" in res.stderr
    res = runner.invoke(cli, ["validate", str(moved / "tanks.toml"), tanks["val"], "--model",
                              str(moved / "tanks.py"), "--x0", "fit"])
    assert res.exit_code == 0, res.output


# ------------------------------------------------------------------ no rig assumptions
def test_generic_methods_name_the_columns_and_believe_written_units(tmp_path):
    t, u, y, _ = tf_record(12, x0=(0.3, 0.0))
    path = tmp_path / "lab.csv"
    write_csv(path, {"t": t, "v_pitch [V]": u, "pitch [rad]": y})
    for exp in ("tf", "arx"):
        with pytest.raises(InputError, match=r"no column 'u1' \(the CE150's default --input\): "
                                             r"name the input signal with --input \(the log's "
                                             r"columns: v_pitch, pitch\)"):
            run_experiment(exp, [str(path)])
    r = run_experiment("tf", [str(path)], options={**TF, "input": "v_pitch",
                                                   "output": "pitch"}).result
    assert r.diagnostics["fit_percent"] > 90
    # a slow record without a unit on t: believed as seconds by a generic method, and said
    slow = tmp_path / "slow.csv"
    write_csv(slow, {"t": t * 100, "u": u, "y [V]": y})
    r = run_experiment("tf", [str(slow)], options=TF).result
    assert any("states no unit and samples every 5 s" in w for w in r.warnings)
    assert r.parameters["den_2"].value == pytest.approx(DEN[2] / 100 ** 2, rel=0.05)


def test_a_degree_unit_beyond_the_nominal_range_is_a_warning(tmp_path):
    """sensor-calibration with 'angle [deg]' up to 150°: the written unit is believed, the
    nominal range named in a warning; without a unit the same numbers are refused."""
    ang = np.linspace(-30, 150, 7)
    y = 0.01 * ang - 0.2
    labelled, bare = tmp_path / "cal.csv", tmp_path / "bare.csv"
    write_csv(labelled, {"axis": ["elev"] * 7, "angle [deg]": ang, "y": y})
    write_csv(bare, {"axis": ["elev"] * 7, "angle": np.radians(ang) * 57.3, "y": y})
    r = run_experiment("sensor-calibration", [str(labelled)]).result
    assert any("beyond the CE150's nominal elev range" in w and "±1.73 rad" in w
               for w in r.warnings), r.warnings
    assert r.parameters["k_elev"].value == pytest.approx(0.01 * 180 / np.pi, rel=1e-6)
    with pytest.raises(InputError, match="degrees\\? name the column 'angle \\[deg\\]'"):
        run_experiment("sensor-calibration", [str(bare)])


# ------------------------------------------------------------------ a real log
REAL = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "real", "heli2dof-lab")
needs_real = pytest.mark.skipif(not os.path.isdir(REAL), reason="../shared/real/heli2dof-lab absent")


@needs_real
def test_real_pitch_dead_time_and_validation_interface(runner, tmp_path):
    """The 2-DOF lab pitch (t 0.02–12.06 s): the default fit names the dead time its residuals
    hold; with --delay estimate --x0 zero the fit reaches 85 % and validate on the file gives
    the fit's own figure on the same window, and one record per log on others."""
    pitch, yaw = os.path.join(REAL, "pitch_may19_1.csv"), os.path.join(REAL, "yaw_may19_1.csv")
    win = {"input": "v_pitch", "output": "pitch", "poles": 2, "zeros": 1, "t_start": 0.02,
           "t_end": 12.06}
    plain = run_experiment("tf", [pitch], options=win).result
    assert any("dead time" in w and "--delay estimate" in w for w in plain.warnings)
    out = tmp_path / "pitch.toml"
    res = runner.invoke(cli, ["fit", "tf", pitch, "--input", "v_pitch", "--output", "pitch",
                              "--poles", "2", "--zeros", "1", "--delay", "estimate", "--x0",
                              "zero", "--t-start", "0.02", "--t-end", "12.06", "-o", str(out),
                              "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["diagnostics"]["fit_percent"] > 85 > plain.diagnostics["fit_percent"]
    assert doc["parameters"]["delay"]["value"] == pytest.approx(0.6, abs=0.05)
    res = runner.invoke(cli, ["validate", str(out), pitch, yaw, "--t-start", "0.02", "--t-end",
                              "12.06", "--json"])
    assert res.exit_code == 0, res.output
    same, other = json.loads(res.stdout)["diagnostics"]["validation"]
    assert same["fit_percent"] == pytest.approx(doc["diagnostics"]["fit_percent"], abs=1e-6)
    assert same["x0"] == other["x0"] == "zero" and other["file"] == yaw
