"""Model kinds (issue 32): every kind's parameter file is a typed stored model
(``api.load``), validated by ``api.validate`` with the same numbers as ``heli-id validate``;
a linear kind in the loop (``--compare``), several outputs included; a grey-box file that
records its bundled model validates without ``--model``; one numerical Jacobian and one
fit % in the tree."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

import heli_id
from heli_id import api
from heli_id.cli import cli
from heli_id.io.load import load_records

from conftest import ROOT

DATA = ROOT / "datasets" / "ce150-a"
REAL = ROOT.parent / "shared" / "real"


def two_by_two(path, seed: int, n: int = 1500, T: float = 0.02) -> str:
    """u1, u2 held random binary; y_elev from u1 (a damped pair), y_azim from u1 (a
    slower pair; u2 drives nothing): the CE150's signal names, a linear truth, small noise."""
    from scipy.signal import cont2discrete, dlsim, tf2ss

    from heli_id.io.csv import write_csv

    rng = np.random.default_rng(seed)
    u = [np.repeat(rng.choice([-0.1, 0.1], n // 25 + 1), 25)[:n] for _ in range(2)]

    def sim(num, den, x):
        Ad, Bd, Cd, Dd, _ = cont2discrete(tf2ss(num, den), T, method="zoh")
        return dlsim((Ad, Bd, Cd, Dd, T), x)[1].ravel()
    y1 = sim([4.0], [1, 0.8, 4.0], u[0])
    y2 = sim([1.0], [1, 0.5, 1.0], u[0])
    write_csv(path, {"t [s]": np.arange(n) * T, "u1": u[0], "u2": u[1],
                     "y_elev": y1 + 0.002 * rng.standard_normal(n),
                     "y_azim": y2 + 0.002 * rng.standard_normal(n)})
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One parameter file of each linear kind, fitted on a simulated 2×2 record (the tf and
    arx files on the bundled CE150 PRBS log)."""
    from click.testing import CliRunner

    tmp = tmp_path_factory.mktemp("kinds")
    runner = CliRunner()
    prbs = str(DATA / "arx_prbs.csv")
    from heli_id.kinds.hw import virtual

    est = two_by_two(tmp / "est.csv", 1)
    out = {"est": est, "val": two_by_two(tmp / "val.csv", 2)}
    virtual.write_csv(str(tmp / "hw_est.csv"), seed=11)
    virtual.write_csv(str(tmp / "hw_val.csv"), seed=12)
    out["hw_val"] = str(tmp / "hw_val.csv")
    for kind, data, args in (
            ("tf", prbs, ["--input", "u1", "--output", "y_elev", "--poles", "2",
                          "--t-start", "5"]),
            ("tf2", est, ["--input", "u1", "--output", "y_elev", "--output", "y_azim",
                          "--poles", "2"]),
            ("arx", prbs, ["--input", "u1", "--output", "y_elev"]),
            ("ss", est, ["--input", "u1", "--input", "u2", "--output", "y_elev",
                         "--output", "y_azim", "--order", "4"]),
            ("hw", str(tmp / "hw_est.csv"), ["--input", "v", "--output", "y", "--poles", "2",
                                             "--zeros", "1", "--input-nonlinearity",
                                             "deadzone", "--output-nonlinearity",
                                             "saturation", "--x0", "zero"])):
        path = tmp / f"{kind}.toml"
        res = runner.invoke(cli, ["fit", kind.rstrip("2"), data, *args, "-o", str(path),
                                  "--no-report"])
        assert res.exit_code == 0, res.output
        out[kind] = str(path)
    return out


def _cli_records(runner, path, *logs, extra=()):
    res = runner.invoke(cli, ["validate", path, *logs, "--json", *extra])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)["diagnostics"]["validation"]


@pytest.mark.parametrize("kind", ["tf", "tf2", "arx", "ss", "hw"])
def test_api_validate_gives_the_commands_numbers(kind, files, runner, tmp_path):
    prbs = str(DATA / "arx_prbs_validation.csv")
    log = {"tf": prbs, "arx": prbs, "hw": files["hw_val"]}.get(kind, files["val"])
    want = _cli_records(runner, files[kind], log)
    got = api.validate(files[kind], log).records
    assert len(got) == len(want) == 1
    assert got[0].to_json()["fit_percent"] == pytest.approx(want[0]["fit_percent"], rel=1e-12)
    model = api.load(files[kind])
    assert model.kind == kind.rstrip("2")
    res = runner.invoke(cli, ["simulate", files[kind], log, "-o", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    sim = model.simulate(load_records(log)[0])
    assert set(model.outputs) <= set(sim) and sim["t"].size == sim[model.outputs[0]].size
    assert np.all(np.isfinite(sim[model.outputs[0]]))


def test_rig_file_validates_the_same_both_ways(runner):
    rig, log = str(DATA / "truth.toml"), str(DATA / "arx_prbs_validation.csv")
    want = _cli_records(runner, rig, log, extra=["--t-end", "20"])
    got = api.validate(rig, log, t_end=20).records
    for a, b in zip(got, want):
        assert a.to_json()["fit_percent"] == pytest.approx(b["fit_percent"], rel=1e-9)
    model = api.load(rig)
    assert model.kind == "rig"
    sim = model.simulate(load_records(log)[0].window(None, 5.0))
    assert {"y_elev", "y_azim"} <= set(sim)


def test_a_fit_with_a_truth_file_as_params_is_the_fits_model(runner, tmp_path):
    """fit tf --params truth.toml carries the virtual rig's values into its file: the file is
    still the tf model (validate checks the fitted tf, not the CE150 model); a rig's merged
    file from a rig experiment's run stays the rig's."""
    out = tmp_path / "tf_up.toml"
    res = runner.invoke(cli, ["fit", "tf", str(DATA / "arx_prbs.csv"), "--params",
                              str(DATA / "truth.toml"), "--poles", "2", "--zeros", "0",
                              "-o", str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    assert api.load(out).kind == "tf"
    rig = tmp_path / "motor.toml"
    res = runner.invoke(cli, ["fit", "motor-static", str(DATA / "motor_static.csv"),
                              "--params", str(DATA / "truth.toml"), "-o", str(rig),
                              "--no-report"])
    assert res.exit_code == 0, res.output
    assert api.load(rig).kind == "rig"


def test_the_simulated_linear_model_is_the_validated_one(files):
    """simulate from rest equals validate's simulation from rest over the whole record (the
    same stored model); by default validate scores the fit's own window, as the command."""
    log = load_records(str(DATA / "arx_prbs_validation.csv"))[0]
    model = api.load(files["tf"])
    whole = (None, None)
    sim = model.simulate(log, x0="zero")
    rec = model.validate([log], x0="zero", window=whole).records[0]
    y = log.signal("y_elev")
    fp = 100 * (1 - np.linalg.norm(y - sim["y_elev"]) / np.linalg.norm(y - y.mean()))
    assert rec.fit_percent == pytest.approx(fp, rel=1e-12)
    # one record, several, or a list of them: the same records (interface: .validate(records…))
    one = model.validate(log, x0="zero", window=whole)
    assert one.records[0].fit_percent == rec.fit_percent
    assert [r.fit_percent for r in model.validate(log, log, x0="zero", window=whole).records] \
        == [rec.fit_percent] * 2
    # one output's fit % keyed by its name, as the file names it (never '')
    assert one.diagnostics["fit_percent"] == {"y_elev": rec.fit_percent}
    # the default: the fit's own window, said, and what heli-id validate gives
    own = model.validate(log, x0="zero")
    assert any(n.startswith("window: the fit's own") for n in own.notes)
    cli_own = api.validate(files["tf"], str(DATA / "arx_prbs_validation.csv"), x0="zero")
    assert own.records[0].fit_percent == cli_own.records[0].fit_percent != rec.fit_percent


def test_two_output_tf_in_the_loop(files, runner, tmp_path):
    """A two-output tf file beside the rig in the loop: its outputs simulated in the loop
    (no KeyError), fit % of each loop's signals."""
    res = runner.invoke(cli, ["validate", str(DATA / "truth.toml"),
                              str(DATA / "closed_loop_pid.csv"), "--controller",
                              str(DATA / "pid.toml"), "--compare", files["tf2"], "--json"])
    assert res.exit_code in (0, 1), res.output
    assert "Traceback" not in res.output and "KeyError" not in res.output
    if res.exit_code == 1:
        assert len(res.stderr.strip().splitlines()) == 1
    else:
        fits = json.loads(res.stdout)["diagnostics"]["fit_percent_by_model"]
        assert f"model {files['tf2']}" in fits


def test_a_nonlinear_kind_is_refused_in_the_loop_in_one_line(runner, tmp_path):
    res = runner.invoke(cli, ["validate", str(DATA / "truth.toml"),
                              str(DATA / "closed_loop_pid.csv"), "--controller",
                              str(DATA / "pid.toml"), "--compare", str(DATA / "truth.toml")])
    assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(not (REAL / "quanser-3dof-ctu").is_dir(), reason="../shared/real absent")
def test_a_bundled_model_file_validates_without_model(runner, tmp_path):
    data = str(REAL / "quanser-3dof-ctu" / "meas3b.csv")
    out = tmp_path / "laas.toml"
    res = runner.invoke(cli, ["fit", "greybox", data, "--model", "quanser-laas", "--x0",
                              "zero", "--t-end", "9", "-o", str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    want = _cli_records(runner, str(out), data, extra=["--t-start", "9"])
    got = api.validate(out, data, t_start=9).records
    assert got[0].to_json()["fit_percent"]["elev"] == pytest.approx(
        want[0]["fit_percent"]["elev"], rel=1e-12)
    model = api.load(out)
    assert model.kind == "greybox" and model.spec == "quanser-laas"
    sim = model.simulate(load_records(data)[0].window(0, 2))
    assert {"travel", "elev", "pitch"} <= set(sim)


@pytest.mark.parametrize("weights", ["spread", "none"])
def test_greybox_fit_validate_scores_as_validate(runner, tmp_path, weights):
    """``fit greybox --validate`` and ``heli-id validate`` of its file give one held-out
    record's fit % to 1e-9, each record's initial state estimated with the outputs weighted
    by that record's own spread (not the fit's weights): a synthetic LAAS flight fitted on
    its first two thirds, validated on the last third and on another record's."""
    from test_greybox_carryover import flight

    logs = [flight(tmp_path / f"laas{s}.csv", seed=s, noise=[0.0015, 0.004, 0.001])
            for s in (1, 2)]
    out = tmp_path / "laas.toml"
    res = runner.invoke(cli, ["fit", "greybox", logs[0], "--model", "quanser-laas", "--x0",
                              "zero", "--weights", weights, "--starts", "0", "--t-end", "9.76",
                              "--validate", logs[0], "--validate", logs[1],
                              "--validate-t-start", "9.76", "--validate-x0", "estimate",
                              "-o", str(out), "--json", "--no-report"])
    assert res.exit_code == 0, res.output
    fitted = json.loads(res.stdout)["diagnostics"]["validation"]
    checked = _cli_records(runner, str(out), *logs, extra=["--t-start", "9.76", "--x0",
                                                           "estimate"])
    assert len(fitted) == len(checked) == 2
    for a, b in zip(fitted, checked):
        assert a["fit_percent"] == pytest.approx(b["fit_percent"], rel=0, abs=1e-9)
        assert min(a["fit_percent"].values()) > 80        # the truth's structure carries over


def test_greybox_horizon_fit_validate_scores_as_validate(runner, tmp_path):
    """A ``--horizon`` fit is scored on a held-out record by its horizon's predictions, each
    piece from its own estimated state, by ``fit greybox --validate`` and by ``heli-id
    validate`` of its file alike (which reads the horizon the file records): the same
    records to 1e-9, each saying what its fit % is of; another --x0 is refused in one line."""
    from test_greybox_carryover import flight

    logs = [flight(tmp_path / f"laas{s}.csv", seed=s, noise=[0.0015, 0.004, 0.001])
            for s in (1, 2)]
    out = tmp_path / "laas_h.toml"
    res = runner.invoke(cli, ["fit", "greybox", logs[0], "--model", "quanser-laas",
                              "--horizon", "2", "--t-start", "2", "--validate", logs[1],
                              "-o", str(out), "--json", "--no-report"])
    assert res.exit_code == 0, res.output
    diags = json.loads(res.stdout)["diagnostics"]
    fitted = diags["validation"]
    kind = "2 s predictions, each piece from its own estimated state"
    assert diags["validation_fit_percent_kind"] == kind
    res = runner.invoke(cli, ["validate", str(out), logs[1], "--t-start", "2", "--json"])
    assert res.exit_code == 0, res.output
    checked = json.loads(res.stdout)["diagnostics"]
    assert checked["fit_percent_kind"] == kind
    assert len(fitted) == len(checked["validation"]) == 1
    a, b = fitted[0], checked["validation"][0]
    assert a["fit_percent_kind"] == b["fit_percent_kind"] == kind
    assert a["window"] == b["window"] and a["x0"] == b["x0"] == "estimate"
    assert a["fit_percent"] == pytest.approx(b["fit_percent"], rel=0, abs=1e-9)
    assert min(a["fit_percent"].values()) > 80        # the truth's structure carries over
    res = runner.invoke(cli, ["validate", str(out), logs[1], "--x0", "zero"])
    assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1
    assert "--x0 zero and a 2 s horizon" in res.stderr


def test_x0_data_holds_the_rigs_measured_angles(runner):
    """validate RIG.toml LOG --x0 data: the CE150 model's elevation held at the record's
    first measured value (through the calibration), its rate and lags estimated: a record
    labelled data, followed about as well as with the angle estimated too."""
    from heli_id.io.params import read_params

    rig, log = str(DATA / "truth.toml"), str(DATA / "body_dynamics_03.csv")
    runs = {}
    for mode in ("data", "estimate"):
        res = runner.invoke(cli, ["validate", rig, log, "--t-end", "20", "--x0", mode,
                                  "--json"])
        assert res.exit_code == 0, res.output
        runs[mode] = json.loads(res.stdout)["diagnostics"]
    (rec,) = runs["data"]["validation"]
    assert rec["x0"] == "data"
    p = read_params(rig).parameters
    y0 = load_records(log)[0].signal("y_elev")[0]
    assert runs["data"]["x0"]["elev"] == pytest.approx(
        (y0 - p["y_elev0"].value) / p["k_elev"].value, rel=1e-12)
    assert runs["estimate"]["x0"]["elev"] != runs["data"]["x0"]["elev"]
    fe = runs["estimate"]["validation"][0]["fit_percent"]["y_elev"]
    assert fe - 2 < rec["fit_percent"]["y_elev"] <= fe + 1e-9


@pytest.mark.parametrize("kind", ["tf", "ss", "hw"])
def test_x0_data_refused_saying_what_it_is_for(kind, files, runner):
    """A linear or block model's states are not measured signals: --x0 data is refused in
    one line that says what data is for, and which starts the kind takes."""
    log = {"tf": str(DATA / "arx_prbs_validation.csv"), "hw": files["hw_val"]}.get(
        kind, files["val"])
    res = runner.invoke(cli, ["validate", files[kind], log, "--x0", "data"])
    assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1, res.output
    assert "are not signals a record measures (data holds the measured states at their " \
           "first values and estimates the rest" in res.stderr
    assert "give --x0 " in res.stderr


# ------------------------------------------------------------------ one of each
def _functions():
    pkg = Path(heli_id.__file__).resolve().parent
    for p in sorted(pkg.rglob("*.py")):
        for n in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(n, ast.FunctionDef):
                yield p.relative_to(pkg).as_posix(), n


def test_one_numerical_jacobian():
    """Finite differences are taken in one place: ``fd_jacobian`` of the solver core's
    jacobian module; no other function differences a residual along a unit vector."""
    hits = []
    for path, fn in _functions():
        src = ast.unparse(fn)
        if fn.name == "fd_jacobian" or ("np.zeros(x.size)" in src and "e[j]" in src):
            hits.append(f"{path}:{fn.name}")
    assert len(hits) == 1 and hits[0].endswith("jacobian.py:fd_jacobian"), hits


def test_one_fit_percent():
    """fit % = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖) is written in the solver core's metrics module only."""
    hits = []
    for path, fn in _functions():
        src = ast.unparse(fn)
        if "np.linalg.norm" in src and "100" in src and "1 -" in src.replace("1.0 -", "1 -"):
            hits.append(f"{path}:{fn.name}")
    assert hits and all(h.startswith(("fitting/metrics.py", "solvers/metrics.py"))
                        for h in hits), hits


def test_validate_scores_over_the_fits_window_by_default(runner, tmp_path):
    """fit --validate scores a record over the fit's window (interface: default the fit's
    window); heli-id validate of the file did over the whole record, so the two lists
    differed unless the window was given again."""
    est, val = str(DATA / "arx_prbs.csv"), str(DATA / "arx_prbs_validation.csv")
    out = tmp_path / "tf.toml"
    res = runner.invoke(cli, ["fit", "tf", est, "--poles", "2", "--t-start", "20", "--t-end",
                              "60", "--validate", val, "-o", str(out), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    own = json.loads(res.stdout)["diagnostics"]["validation"]
    got = api.validate(out, val)
    assert [r.window for r in got.records] == [tuple(r["window"]) for r in own]
    assert [r.fit_percent for r in got.records] == pytest.approx(
        [r["fit_percent"] for r in own], rel=1e-9)
    assert any("window: the fit's own, t = 20 s … 60 s" in n for n in got.notes)
    whole = api.validate(out, val, t_start=-1e9)                # another window when asked
    assert whole.records[0].window != got.records[0].window
