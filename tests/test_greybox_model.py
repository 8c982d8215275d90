"""fit greybox --model FILE: a user's model file fitted to records simulated independently of
heli-id (scipy's solve_ivp, inputs held) with a known truth; x0 modes; simulate and validate
--model; manifests with a model file; every bad model file refused in one line; and the CTU
lab's real Quanser log against MATLAB nlgreyest's published fit."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.errors import InputError
from heli_id.io.csv import write_csv
from heli_id.workflows.runner import run_experiment

from conftest import within, write

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "real" / "quanser-3dof-ctu"
needs_real = pytest.mark.skipif(not (REAL / "meas3b.csv").exists(),
                                reason="../shared/real/quanser-3dof-ctu absent")

MODEL = '''
import casadi as ca

STATES = ["theta", "omega", "m"]
STATE_UNITS = ["rad", "rad/s", "1"]
INPUTS = ["u"]
OUTPUTS = ["theta", "m"]
PARAMETERS = {
    "a": {"value": 1.0, "lower": 0.0, "unit": "1/s^2"},
    "b": {"value": 0.1, "lower": 0.0, "unit": "1/s"},
    "c": {"value": 0.5, "unit": "1/s^2"},
    "T": {"value": 0.5, "lower": 0.01, "unit": "s"},
}

def ode(x, u, p):
    return ca.vertcat(x[1], -p["a"] * ca.sin(x[0]) - p["b"] * x[1] + p["c"] * x[2],
                      (u[0] - x[2]) / p["T"])
'''
TRUTH = {"a": 4.0, "b": 0.5, "c": 2.0, "T": 0.2}


def simulate_truth(seed, n=1000, dt=0.02, x0=(0.3, 0.0, 0.0), noise=(0.005, 0.01),
                   truth=TRUTH):
    """The model's truth by scipy's adaptive integrator, sample by sample (input held)."""
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(seed)
    u = np.repeat(np.sign(rng.standard_normal(n // 25 + 1)), 25)[:n] * 0.4
    a, b, c, T = (truth[k] for k in "abcT")
    x = np.array(x0, float)
    X = np.zeros((n, 3))
    for k in range(n):
        X[k] = x
        if k + 1 < n:
            x = solve_ivp(lambda t, s: [s[1], -a * np.sin(s[0]) - b * s[1] + c * s[2],
                                        (u[k] - s[2]) / T], (0, dt), x, rtol=1e-10,
                          atol=1e-12).y[:, -1]
    y = X[:, [0, 2]] + rng.standard_normal((n, 2)) * np.asarray(noise)
    return {"t": np.arange(n) * dt, "u": u, "theta": y[:, 0], "m": y[:, 1]}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("greybox")
    model = write(d / "pend.py", MODEL)
    est, val = d / "est.csv", d / "val.csv"
    write_csv(est, {("t [s]" if k == "t" else k): v for k, v in simulate_truth(1).items()})
    write_csv(val, {("t [s]" if k == "t" else k): v
                    for k, v in simulate_truth(2, x0=(-0.2, 0.5, 0.1)).items()})
    return {"dir": d, "model": model, "est": os.fspath(est), "val": os.fspath(val)}


@pytest.mark.parametrize("weights", ["noise", "spread"])
def test_truth_recovered_from_a_poor_start(files, weights):
    out = run_experiment("greybox", [files["est"]], options={"model": files["model"],
                                                             "weights": weights,
                                                             "validate": files["val"]})
    r = out.result
    for k, v in TRUTH.items():
        p = r.parameters[k]
        assert p.stderr > 0
        assert within(p.value, v, p.stderr, k=4, rel=0.03), (k, p.value, p.stderr)
    assert r.diagnostics["fit_percent"]["theta"] > 95
    (v,) = r.diagnostics["validation"]
    assert v["fit_percent"]["theta"] > 95 and v["x0"] == "estimate" and v["file"] == files["val"]
    assert set(v["rmse"]) == {"theta", "m"} and v["rmse"]["theta"] < 0.01   # noise 0.005 rad
    x0 = r.diagnostics["initial_states"][0]
    assert abs(x0["theta"] - 0.3) < 0.02 and abs(x0["omega"]) < 0.1
    if weights == "noise":
        # the noise levels estimated with the fit: 0.005 and 0.01 as simulated
        w = r.diagnostics["output_weights"]
        assert 1 / w["theta"] == pytest.approx(0.005, rel=0.15)
        assert 1 / w["m"] == pytest.approx(0.01, rel=0.15)


def test_a_far_start_is_lifted_to_multiple_shooting(files):
    """Gains of the wrong sign and a pendulum ten times too slow (the model file's start: an
    --init is a start beside the file's own): single shooting from there is lost; auto lifts
    it (nodes from the data) and reaches the truth."""
    far = MODEL
    for k, v in {"a": 0.4, "b": 3.0, "c": -4.0, "T": 2.0}.items():
        old = next(ln for ln in MODEL.splitlines() if ln.startswith(f'    "{k}": '))
        far = far.replace(old, re.sub(r'"value": [^,]+', f'"value": {v}', old))
    assert far.count('"value"') == 4 and '"c": {"value": -4.0' in far
    out = run_experiment("greybox", [files["est"]],
                         options={"model": write(files["dir"] / "far.py", far)}).result
    assert out.diagnostics["shooting"] == "multiple" and out.diagnostics["lifted_because"]
    for k, v in TRUTH.items():
        p = out.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.03), (k, p.value, p.stderr)
    single = run_experiment("greybox", [files["est"]],
                            options={"model": files["model"], "shooting": "multiple"}).result
    for k in TRUTH:
        assert single.parameters[k].value == pytest.approx(out.parameters[k].value, rel=1e-4)


def test_a_model_that_does_not_follow_the_data_says_so(files, tmp_path):
    """theta logged from another experiment (noise only): the fit cannot follow it, and the
    run says so in words; validation on a record it does not describe, worse than its mean,
    is said too."""
    cols = simulate_truth(1)
    rng = np.random.default_rng(5)
    noisy = tmp_path / "noise.csv"
    write_csv(noisy, {**{("t [s]" if k == "t" else k): v for k, v in cols.items()},
                      "theta": 0.3 * rng.standard_normal(cols["t"].size)})
    r = run_experiment("greybox", [str(noisy)], options={"model": files["model"]}).result
    assert r.diagnostics["fit_percent"]["theta"] < 50
    assert any(w.startswith("the model follows theta at only") for w in r.warnings), r.warnings
    good = run_experiment("greybox", [files["est"]], options={"model": files["model"],
                                                              "validate": str(noisy)}).result
    assert good.diagnostics["validation"][0]["fit_percent"]["theta"] < 0
    assert any("does not carry over to" in w and "theta" in w for w in good.warnings)
    assert not any(w.startswith("the model follows") for w in good.warnings)


def test_x0_modes_and_fix(files):
    # zero initial state where the record starts at 0.3 rad: a worse fit than estimating it
    z = run_experiment("greybox", [files["est"]], options={"model": files["model"],
                                                           "x0": "zero"}).result
    e = run_experiment("greybox", [files["est"]], options={"model": files["model"],
                                                           "x0": "data"}).result
    assert z.diagnostics["initial_states"][0]["theta"] == 0.0
    assert e.diagnostics["initial_states"][0]["theta"] == pytest.approx(
        simulate_truth(1)["theta"][0])
    assert z.diagnostics["fit_percent"]["theta"] < e.diagnostics["fit_percent"]["theta"]
    # --fix holds T at a wrong value: the others absorb it, T is reported fixed
    f = run_experiment("greybox", [files["est"]], options={"model": files["model"],
                                                           "fix": "T"}).result
    assert f.parameters["T"].value == 0.5 and f.parameters["T"].experiment.endswith("(fixed)")
    assert f.parameters["T"].stderr is None
    assert f.diagnostics["fit_percent"]["m"] < 90


def test_cli_fit_simulate_validate(files, runner, tmp_path):
    out = tmp_path / "pend.toml"
    res = runner.invoke(cli, ["fit", "greybox", files["est"], "--model", files["model"],
                              "-o", str(out), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert set(doc["diagnostics"]["fit_percent"]) == {"theta", "m"}
    res = runner.invoke(cli, ["validate", str(out), files["val"], "--model", files["model"],
                              "--json"])
    assert res.exit_code == 0, res.output
    fits = json.loads(res.stdout)["diagnostics"]["fit_percent"]
    assert fits["theta"] > 95 and fits["m"] > 90
    # a window of the record, and the initial states as the fit took them (estimate) by default
    res = runner.invoke(cli, ["validate", str(out), files["val"], "--model", files["model"],
                              "--t-start", "10"])
    assert res.exit_code == 0, res.output
    assert "note: initial states: --x0 estimate, as the fit of" in res.output
    zero = tmp_path / "pend_zero.toml"
    assert runner.invoke(cli, ["fit", "greybox", files["est"], "--model", files["model"],
                               "--x0", "zero", "-o", str(zero), "--no-report"]).exit_code == 0
    res = runner.invoke(cli, ["validate", str(zero), files["val"], "--model", files["model"],
                              "--json"])
    assert json.loads(res.stdout)["diagnostics"]["x0"] == "zero"
    res = runner.invoke(cli, ["validate", str(out), files["val"], "--model", files["model"],
                              "--t-start", "500"])
    assert res.exit_code == 1 and "no samples with --t-start 500 s" in res.stderr
    sim = tmp_path / "sim.csv"
    res = runner.invoke(cli, ["simulate", str(out), files["val"], "--model", files["model"],
                              "-o", str(sim)])
    assert res.exit_code == 0, res.output
    from heli_id.io.load import load_records

    (rec,) = load_records(sim)
    assert rec.unit("theta") == "rad" and rec.has("omega")
    # from rest, no noise: the simulated m is the first-order lag of u exactly
    truth = simulate_truth(2, x0=(0.0, 0.0, 0.0), noise=(0.0, 0.0))
    assert np.max(np.abs(rec.signal("m") - truth["m"])) < 0.02


def test_manifest_resolves_the_model_file(files, tmp_path):
    from heli_id.workflows.batch import load_manifest, run_key

    man = write(tmp_path / "m.toml", f'''
[rig]
id = "pend-1"
[[run]]
experiment = "greybox"
data = ["{files['est']}"]
options = {{ model = "{os.path.relpath(files['model'], tmp_path)}" }}
''')
    m = load_manifest(man)
    (run,) = m.runs
    assert run.options["model"] == os.path.normpath(files["model"])
    assert run.name == "greybox-pend"
    from heli_id.io.params import ParameterSet

    key = run_key(run, ParameterSet())
    Path(files["model"]).write_text(MODEL + "\n# edited\n")
    try:
        assert run_key(run, ParameterSet()) != key     # the model file is in the reuse key
    finally:
        Path(files["model"]).write_text(MODEL)


BAD = {
    "import": ("import casadi as ca\nimport no_such_module_xyz\n", "line 2"),
    "syntax": ("STATES = [\n", "does not parse"),
    "no_states": (MODEL.replace('STATES = ["theta", "omega", "m"]', ""), "STATES"),
    "bad_param": (MODEL.replace('"c": {"value": 0.5, "unit": "1/s^2"}', '"c": "big"'),
                  "parameter 'c'"),
    "out_of_bounds": (MODEL.replace('"value": 0.5, "lower": 0.01', '"value": 0.0, "lower": 0.01'),
                      "outside its bounds"),
    "ode_size": (MODEL.replace("(u[0] - x[2]) / p[\"T\"])", "(u[0] - x[2]) / p[\"T\"], 0)"),
                 "returns 4 values for 3 states"),
    "output_size": (MODEL + "\ndef output(x, u, p):\n    return x[0]\n",
                    "returns 1 values for 2 outputs"),
    "nan": (MODEL.replace("- p[\"b\"] * x[1]", "- p[\"b\"] * x[1] + ca.sqrt(x[2] - 1)"),
            "gives nan"),
    "column": (MODEL.replace('INPUTS = ["u"]', 'INPUTS = ["v_f"]'), "column 'v_f'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_model_files_refused_in_one_line(files, runner, tmp_path, case):
    text, what = BAD[case]
    path = write(tmp_path / f"{case}.py", text)
    out = tmp_path / "x.toml"
    res = runner.invoke(cli, ["fit", "greybox", files["est"], "--model", path, "-o", str(out)])
    assert res.exit_code == 1, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert what in err and ("x.toml" not in err)
    assert (path in err) or ("est.csv" in err)
    assert not out.exists() and not out.with_suffix(".pdf").exists()


def test_unknown_model_fix_and_init(files):
    with pytest.raises(InputError, match="no such model file"):
        run_experiment("greybox", [files["est"]], options={"model": "nosuch.py"})
    with pytest.raises(InputError, match="--fix zz"):
        run_experiment("greybox", [files["est"]], options={"model": files["model"], "fix": "zz"})
    with pytest.raises(InputError, match="--init q"):
        run_experiment("greybox", [files["est"]], options={"model": files["model"]},
                       init={"q": 1.0})
    with pytest.raises(InputError, match="give the model"):
        run_experiment("greybox", [files["est"]])


def test_bundled_models_load():
    from heli_id.models.modelfile import BUNDLED, load_model

    for name in BUNDLED:
        m = load_model(name)
        assert m.states and m.outputs and m.parameters


@needs_real
def test_ctu_meas3b_beats_nlgreyest():
    """models-and-linear.md: nlgreyest from the lab's poor start, zero initial state, gave
    88.44 / 93.72 / 91.78 % (travel, elev, pitch). Same start, same initial state."""
    out = run_experiment("greybox", [str(REAL / "meas3b.csv")],
                         options={"model": "quanser-laas", "x0": "zero"})
    fit = out.result.diagnostics["fit_percent"]
    matlab = {"travel": 88.44, "elev": 93.72, "pitch": 91.78}
    assert sum(fit.values()) > sum(matlab.values())
    for k, v in matlab.items():
        assert fit[k] > v - 0.5, fit
    p = out.result.parameters
    # the physics: gravity restoring elevation, input gains positive, damping positive
    assert p["ae1"].value + p["ae2"].value > 0 and p["be"].value > 0 and p["bt"].value > 0
    assert p["cl"].value > 0 and p["ce"].value > 0
    # ct's optimum lies 0.01 standard errors over its bound 0: said at its bound, as a window
    # whose fit holds it on 0 says
    assert abs(p["ct"].value) < 0.1 * p["ct"].stderr
    assert any(w.startswith("ct at its bound") for w in out.result.warnings), out.result.warnings


@needs_real
def test_ctu_meas3b_nlgreyest_criterion():
    """On nlgreyest's own criterion (raw squared errors, which its parameters evidently
    minimise) heli-id reaches a lower cost than the published parameters do, simulated by the
    same integrator: nlgreyest stopped short."""
    from heli_id.kinds.greybox.experiment import model_for
    from heli_id.solvers.greybox.modelfile import simulate_model
    from heli_id.io.load import load_records
    from heli_id.models.modelfile import prepare

    data = str(REAL / "meas3b.csv")
    ours = run_experiment("greybox", [data], options={"model": "quanser-laas", "x0": "zero",
                                                      "weights": "none"}).result
    model = model_for("quanser-laas")
    preps = prepare(model, load_records(data), "zero")
    published = dict(cl=0.20246, bl=0.10316, ae1=1.36231, ae2=-0.37872, ce=0.044697,
                     be=0.11631, at=-0.46380, ct=0.0076276, bt=0.96212)
    g = simulate_model(model, published, preps, np.ones(3))
    cost_matlab = float(np.sum((g.predictions[0] - preps[0].Y) ** 2))
    assert ours.diagnostics["ssr"] < cost_matlab * 0.999
    fit = ours.diagnostics["fit_percent"]
    for k, v in {"travel": 88.44, "elev": 93.72, "pitch": 91.78}.items():
        assert abs(fit[k] - v) < 0.2, fit


def _disturbed_flight(path, seed: int, sigma: float, noise_seed: int | None = None):
    """A virtual Quanser flown in closed loop (the virtual rig's PD controller and RK4, no
    dead band) with disturbance torques: the rates take white kicks of ``sigma``
    [rad/s/√s]; encoders quantised. Returns the truth of the bundled quanser model's
    parameters."""
    from heli_id.models import quanser
    from heli_id.virtual import quanser as v

    tr = v.draw_truth(seed)
    tr["V_dz"] = 0.0
    tr = quanser.complete(tr)
    dt = 0.01
    t = np.arange(0, 30, dt)
    ctrl = v.pd_controller(tr, lambda k: 0.15 * (1 if (t[k] // 5) % 2 == 0 else -1),
                           lambda k: 0.4 * (1 if (t[k] // 8) % 2 == 0 else -1))
    F, p = quanser.step(dt), quanser.param_vector(tr)
    rng = np.random.default_rng(seed if noise_seed is None else noise_seed)
    x, X, V = np.zeros(6), np.empty((t.size, 6)), np.empty((t.size, 2))
    for k in range(t.size):
        X[k] = x
        V[k] = np.clip(ctrl(x, k), -24, 24)
        x = np.array(F(x, V[k], p)).ravel()
        x[3:] += sigma * np.sqrt(dt) * rng.normal(size=3)
    write_csv(path, {"t": t, "v_f": V[:, 0], "v_b": V[:, 1],
                     "pitch": v.quantise(X[:, 0], 4096), "elev": v.quantise(X[:, 1], 4096),
                     "travel": v.quantise(X[:, 2], 8192)}, {"rig": "disturbed"})
    c = quanser.constants(tr)
    return {"K1": c["L1"] / tr["J_p"], "K_g": c["L2"] / tr["J_e"], "K2": c["L3"] / tr["J_e"],
            "K_l": c["L4"] / tr["J_lambda"]}


def test_horizon_fit_of_a_disturbed_closed_loop_flight(tmp_path):
    """Disturbances take a closed-loop log away from any free-run simulation; fitted as 0.5 s
    predictions, each piece from its own state, the gains come back, with standard errors
    that count the disturbances (cluster-robust; the slow test checks their calibration)."""
    truth = _disturbed_flight(tmp_path / "flight.csv", 1, 0.01)
    r = run_experiment("greybox", [str(tmp_path / "flight.csv")],
                       options={"model": "quanser", "horizon": 0.5}).result
    assert r.diagnostics["pieces"] == 60
    assert r.diagnostics["fit_percent_kind"].startswith("0.5 s predictions")
    naive = r.diagnostics["stderr_white"]
    for k, v in truth.items():
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, rel=0.03), (k, p.value, p.stderr, v)
        assert p.stderr > 0.9 * naive[k], (k, p.stderr, naive[k])


@pytest.mark.slow
def test_horizon_fit_standard_errors_are_calibrated(tmp_path):
    """Over 12 disturbed flights the gains' errors divided by their standard errors have an
    RMS near one (white-noise standard errors give about 2.5)."""
    z = {}
    for seed in range(1, 13):
        truth = _disturbed_flight(tmp_path / "f.csv", seed, 0.01)
        r = run_experiment("greybox", [str(tmp_path / "f.csv")],
                           options={"model": "quanser", "horizon": 0.5}).result
        for k, v in truth.items():
            z.setdefault(k, []).append((r.parameters[k].value - v) / r.parameters[k].stderr)
    for k, zs in z.items():
        assert 0.4 < np.sqrt(np.mean(np.square(zs))) < 1.6, (k, np.round(zs, 2))


def test_horizon_validation_and_refusals(tmp_path):
    """--validate predicts another flight of the same rig piece by piece, as the fit does; a
    horizon of fewer than 10 samples, or longer than the record, is refused in one line."""
    _disturbed_flight(tmp_path / "a.csv", 2, 0.01)
    _disturbed_flight(tmp_path / "b.csv", 2, 0.01, noise_seed=99)
    r = run_experiment("greybox", [str(tmp_path / "a.csv")],
                       options={"model": "quanser", "horizon": 0.5,
                                "validate": str(tmp_path / "b.csv")}).result
    fit, val = r.diagnostics["fit_percent"], r.diagnostics["validation"][0]["fit_percent"]
    for k in ("pitch", "elev", "travel"):
        assert val[k] > 97 and abs(val[k] - fit[k]) < 1.5, (k, fit[k], val[k])
    for h, msg in ((0.05, r"--horizon 0.05 s is 5 samples of .*a.csv \(sampled every 0.01 s\): "
                          r"give at least 0.1 s"),
                   (40.0, r"--horizon 40 s is longer than .*a.csv \(30 s\)")):
        with pytest.raises(InputError, match=msg):
            run_experiment("greybox", [str(tmp_path / "a.csv")],
                           options={"model": "quanser", "horizon": h})
    with pytest.raises(InputError, match="--x0 zero and --horizon"):
        run_experiment("greybox", [str(tmp_path / "a.csv")],
                       options={"model": "quanser", "horizon": 1.0, "x0": "zero"})
    few = run_experiment("greybox", [str(tmp_path / "a.csv")],
                         options={"model": "quanser", "horizon": 3.0}).result  # 10 pieces
    assert few.diagnostics["stderr_kind"].startswith("white residuals")
    assert any("10 pieces of 3 s for 7 parameters: too few" in w for w in few.warnings)


def test_horizon_fit_of_a_virtual_quanser_flight(quanser_rig, tmp_path):
    """A virtual Quanser's closed-loop flight, its elevation as the encoder logs it: no free
    run follows it, its 1 s predictions do. Held at what the static experiments measured
    (the encoder offset from the rest log; the thrust dead band and balance angle from
    elevation-static), the gains and dampings come back at the truth, their standard errors
    carrying what the held values' do (the offset's accelerometer bias moves V_dz)."""
    files, t = quanser_rig["files"], quanser_rig["truth"]
    run_experiment("encoder-offset", [files["rest.csv"]]).params.write(tmp_path / "off.toml")
    steps = [files[f"elev_{k}.csv"] for k in (27, 32, 37, 42) if f"elev_{k}.csv" in files]
    static = run_experiment("elevation-static", steps, params=[str(tmp_path / "off.toml")])
    static.params.write(tmp_path / "static.toml")
    vdz = static.result.parameters["V_dz"]
    assert within(vdz.value, t["V_dz"], vdz.stderr, rel=0.25), (vdz, t["V_dz"])
    r = run_experiment("greybox", [files["flight.csv"]], params=[str(tmp_path / "static.toml")],
                       options={"model": "quanser", "horizon": 1.0}).result
    held = static.params.parameters
    for k in ("e_offset", "V_dz", "e_c"):
        assert r.parameters[k].value == (held[k].value if k in held else 0.0)
    truth = {"K1": t["K1"], "K2": t["K2"], "K_g": -t["V_s0"] * t["K2"],
             "K_l": t["K3"] / t["V_s0"], "d_p": t["B_p"] / t["J_p"], "d_e": t["B_e"] / t["J_e"],
             "d_l": t["B_lambda"] / t["J_lambda"]}
    # K_g and K_l carry the held dead band's uncertainty (2·σ(V_dz)/Vs, about 3 % here)
    rel = {"K1": 0.01, "K2": 0.01, "K_g": 0.06, "K_l": 0.06, "d_p": 0.03, "d_e": 0.03,
           "d_l": 0.03}
    for k, v_true in truth.items():
        p = r.parameters[k]
        assert within(p.value, v_true, p.stderr, rel=rel[k]), (k, p.value, p.stderr, v_true)
    assert min(r.diagnostics["fit_percent"].values()) > 98


def _coloured_greybox(draws: int, tmp_path):
    """The pendulum's record without noise (scipy), then per draw an AR(1) disturbance
    (φ = 0.9) on both outputs: coverage of the published 95 % intervals (Newey-West, the
    residuals failing the whiteness test) and of the white-noise ones (stderr_white)."""
    from scipy.signal import lfilter

    clean = simulate_truth(1, n=600, noise=(0.0, 0.0))
    model = write(tmp_path / "pend.py", MODEL)
    hac = white = 0
    for s in range(draws):
        rng = np.random.default_rng(700 + s)
        d = dict(clean)
        for k, sd in (("theta", 0.01), ("m", 0.02)):
            e = lfilter([1.0], [1.0, -0.9], rng.standard_normal(800))[200:]
            d[k] = clean[k] + sd * e / np.std(e)
        f = tmp_path / f"c{s}.csv"
        write_csv(f, {("t [s]" if k == "t" else k): v for k, v in d.items()})
        r = run_experiment("greybox", [str(f)], options={"model": str(model)}).result
        assert r.diagnostics["stderr_kind"].startswith("Newey-West")
        for k, v in TRUTH.items():
            p = r.parameters[k]
            hac += abs(p.value - v) <= 1.96 * p.stderr
            white += abs(p.value - v) <= 1.96 * r.diagnostics["stderr_white"][k]
    n = draws * len(TRUTH)
    return hac / n, white / n


def test_coloured_disturbance_coverage_light(tmp_path):
    hac, white = _coloured_greybox(8, tmp_path)
    assert 0.85 <= hac <= 1.0, hac
    assert white < 0.75, white


@pytest.mark.slow
def test_coloured_disturbance_coverage_full(tmp_path):
    hac, white = _coloured_greybox(100, tmp_path)
    assert 0.90 <= hac <= 0.98, hac
