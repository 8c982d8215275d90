"""ARX about an operating point far from zero (u about 10 V, y about 0.5 rad): the file stores
the estimation record's means with their units, and every consumer (the fit's own fit %, fit
--validate, heli-id validate, api.load(...).validate, simulate) simulates y = ȳ + G(u − ū) on
the raw signals; simulate writes the model's sample times and validate scores them 100 %;
the fit warns where the output rests while the model moves it; the coefficients, polynomials
and static gain carry units, the gain its delta-method standard error."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.signal import lfilter, lfiltic

from heli_id import api
from heli_id.cli import cli
from heli_id.io.csv import write_csv
from heli_id.io.load import load_records
from heli_id.kinds.arx.estimator import fit_arx
from heli_id.solvers.metrics import fit_percent
from heli_id.workflows.runner import run_experiment

from conftest import within

A = [1.0, -1.5, 0.7]
B = [0.0, 0.05, 0.025]            # nk = 1, nb = 2
GAIN = sum(B) / sum(A)            # 0.375 rad/V
U_OP, Y_OP = 10.0, 0.5            # a rest the truth holds: Y_OP about U_OP
DT, NOISE = 0.1, 0.005
OPTS = ["--input", "u", "--output", "y", "--na", "2", "--nb", "2", "--nk", "1"]


def _truth(u, y_past=None, u_past=None):
    """The noise-free output of the truth, y − Y_OP = B/A·(u − U_OP), from a past at rest."""
    zi = lfiltic(B, A, [0.0, 0.0] if y_past is None else y_past,
                 [0.0, 0.0] if u_past is None else u_past)
    return Y_OP + lfilter(B, A, u - U_OP, zi=zi)[0]


def _record(path, seed: int, n: int, level: float = U_OP, hold: int = 6):
    """A held random binary input of ±1 V about ``level`` after 30 samples at rest at U_OP,
    the truth's output plus white noise, written with units: (file, input, clean output)."""
    rng = np.random.default_rng(seed)
    u = level + np.repeat(rng.choice([-1.0, 1.0], n // hold + 1), hold)[:n]
    u[:30] = U_OP
    clean = _truth(u)
    y = clean + NOISE * rng.standard_normal(n)
    write_csv(path, {"t [s]": np.arange(n) * DT, "u [V]": u, "y [rad]": y})
    return str(path), u, clean


def test_every_consumer_simulates_about_the_estimation_operating_point(runner, tmp_path):
    """A validation record at another level (about 11 V) is simulated about the estimation
    record's means, not its own: simulate follows the noise-free truth's level and shape,
    and fit --validate, heli-id validate and api.load(...).validate give one fit %, that of
    the truth itself within a point; the file stores the means with their units."""
    est, ue, ce = _record(tmp_path / "est.csv", 1, 3000)
    val, uv, cv = _record(tmp_path / "val.csv", 2, 800, level=11.0)
    out = tmp_path / "arx.toml"
    res = runner.invoke(cli, ["fit", "arx", est, *OPTS, "--detrend", "mean", "--decimate", "1",
                              "--validate", val, "-o", str(out), "--json", "--no-report"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)["diagnostics"]
    y_est = load_records(est)[0].signal("y")
    assert d["operating_point"] == pytest.approx({"u": ue.mean(), "y": y_est.mean()}, rel=1e-9)
    y_val = load_records(val)[0].signal("y")
    truth_fit = fit_percent(y_val, cv)
    fitted = d["validation"][0]["fit_percent"]
    res = runner.invoke(cli, ["validate", str(out), val, "--json"])
    assert res.exit_code == 0, res.output
    checked = json.loads(res.stdout)["diagnostics"]["validation"][0]["fit_percent"]
    (own,) = api.load(out).validate(load_records(val)[0]).diagnostics["validation"]
    assert fitted == pytest.approx(checked, abs=1e-9) and fitted == pytest.approx(
        own["fit_percent"], abs=1e-9)
    assert abs(fitted - truth_fit) < 1.0, (fitted, truth_fit)
    sim = api.load(out).simulate(load_records(val)[0])
    err = sim["y"] - cv
    assert abs(err.mean()) < 3 * NOISE and np.sqrt(np.mean(err ** 2)) < 5 * NOISE, \
        (err.mean(), np.sqrt(np.mean(err ** 2)))
    np.testing.assert_allclose(sim["u"], uv, rtol=0, atol=1e-12)    # not decimated: as given
    assert d["operating_point_units"] == {"u": "V", "y": "rad"}


def test_simulate_writes_the_model_sample_times_and_validate_scores_them(runner, tmp_path):
    """A decimated model (--decimate 5) simulates at its own Ts: simulate writes those samples
    (the inputs it was driven by, anti-alias filtered, and the outputs, both raw) and
    heli-id validate of that file scores 100 %, taking a record at Ts as it is; a record
    whose rate is not a whole multiple of 1/Ts is refused in one line."""
    est, _, _ = _record(tmp_path / "est.csv", 3, 6000, hold=30)
    val, _, _ = _record(tmp_path / "val.csv", 4, 3000, level=10.5, hold=30)
    out, sim = tmp_path / "arx.toml", tmp_path / "sim.csv"
    res = runner.invoke(cli, ["fit", "arx", est, *OPTS, "--decimate", "5", "-o", str(out),
                              "--no-report"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["simulate", str(out), val, "-o", str(sim)])
    assert res.exit_code == 0, res.output
    (r,) = load_records(str(sim))
    assert np.allclose(np.diff(r.signal("t")), 5 * DT) and r.n == 600
    assert r.unit("y") == "rad" and r.unit("u") == "V"
    assert abs(r.signal("y").mean() - load_records(val)[0].signal("y").mean()) < 0.05
    res = runner.invoke(cli, ["validate", str(out), str(sim), "--t-start", "-1", "--t-end",
                              "1e6", "--json"])
    assert res.exit_code == 0, res.output
    (v,) = json.loads(res.stdout)["diagnostics"]["validation"]
    assert v["fit_percent"] > 99.999, v
    odd = tmp_path / "odd.csv"
    write_csv(odd, {"t [s]": np.arange(400) * 0.3, "u [V]": r.signal("u")[:400],
                    "y [rad]": r.signal("y")[:400]})
    res = runner.invoke(cli, ["validate", str(out), str(odd)])
    assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1, res.output
    assert "sampled every 0.3 s: the ARX model's sample time 0.5 s is not a whole multiple" \
        in res.stderr and "Traceback" not in res.output


def test_fit_warns_where_the_output_rests_while_the_model_moves_it(tmp_path):
    """The output held on a stop over the last 40 % of the estimation record while the input
    goes on moving: fit arx says so (it said nothing; validate did), naming the stretch."""
    path, u, clean = _record(tmp_path / "stop.csv", 5, 2000)
    rec = load_records(path)[0]
    y = rec.signal("y").copy()
    y[1200:] = 0.2                                      # on the stop, exactly (an encoder)
    write_csv(path, {"t [s]": rec.signal("t"), "u [V]": u, "y [rad]": y})
    o = run_experiment("arx", [path], options={"input": "u", "output": "y", "decimate": "1",
                                               "na": "2", "nb": "2", "nk": "1"})
    held = [w for w in o.result.warnings if "the measured output rests over t = " in w]
    assert len(held) == 1, o.result.warnings
    t0 = float(held[0].split("rests over t = ")[1].split("–")[0])
    assert abs(t0 - 120.0) <= 2 * DT, held
    assert " rad: something holds the rig there" in held[0]


def test_units_and_the_static_gain_with_its_delta_method_error(tmp_path):
    """pitch-like units: a's are 1, b's and B(q) the output's unit per the input's, the
    static gain {value, stderr, unit} with the truth within 3 standard errors and 3 %; the
    delta-method standard error agrees with the spread of the gain over noise realisations."""
    est, _, _ = _record(tmp_path / "est.csv", 6, 3000)
    o = run_experiment("arx", [est], options={"input": "u", "output": "y", "decimate": "1",
                                              "na": "2", "nb": "2", "nk": "1"})
    r = o.result
    assert [r.parameters[f"arx_y_a{i}"].unit for i in (1, 2)] == ["1", "1"]
    assert [r.parameters[f"arx_y_b{i}_u"].unit for i in (1, 2)] == ["rad/V", "rad/V"]
    assert r.matrices["arx_A_y"]["unit"] == "1" and r.matrices["arx_B_y_u"]["unit"] == "rad/V"
    g = r.diagnostics["outputs"]["y"]["static_gain"]["u"]
    assert g["unit"] == "rad/V"
    assert within(g["value"], GAIN, g["stderr"], k=3, rel=0.03), g
    from heli_id.kinds.arx.estimator import static_gains

    rng = np.random.default_rng(7)
    u = np.repeat(rng.choice([-1.0, 1.0], 300), 5)
    gains, ses = [], []
    for _ in range(300):
        y = lfilter(B, A, u) + lfilter([1.0], A, 0.05 * rng.standard_normal(u.size))
        m = fit_arx(y, u[:, None], "y", ["u"], 2, [2], [1], DT)
        gu = static_gains(m, "y", ["u"], {"y": "rad", "u": "V"})[0]["u"]
        gains.append(gu["value"])
        ses.append(gu["stderr"])
    assert np.std(gains) == pytest.approx(np.mean(ses), rel=0.2), (np.std(gains), np.mean(ses))
    assert abs(np.mean(gains) - GAIN) < 4 * np.std(gains) / np.sqrt(len(gains))


def test_simulate_from_the_inputs_alone_starts_from_rest(runner, tmp_path):
    """heli-id simulate FILE INPUTS.csv of an ARX file (no output columns): from rest at the
    estimation record's operating point, as --x0 zero on the whole record, and that follows
    the noise-free truth from rest (the record starts at rest at the operating point)."""
    est, _, _ = _record(tmp_path / "est.csv", 5, 3000)
    val, uv, cv = _record(tmp_path / "val.csv", 6, 800)
    out = tmp_path / "arx.toml"
    res = runner.invoke(cli, ["fit", "arx", est, *OPTS, "--detrend", "mean", "--decimate", "1",
                              "-o", str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    inputs = tmp_path / "inputs.csv"
    write_csv(inputs, {"t [s]": np.arange(uv.size) * DT, "u [V]": uv})
    res = runner.invoke(cli, ["simulate", str(out), str(inputs), "-o", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    (s,) = load_records(str(tmp_path / "s.csv"))
    zero = api.load(out).simulate(load_records(val)[0], x0="zero")["y"]
    np.testing.assert_allclose(s.signal("y"), zero, rtol=1e-8, atol=1e-12)   # CSV digits
    err = s.signal("y") - cv
    assert abs(err.mean()) < 3 * NOISE and np.sqrt(np.mean(err ** 2)) < 5 * NOISE
