"""fit greybox's global search, initial states the user knows, and model files that stop being
finite: records simulated independently of heli-id (scipy's solve_ivp, inputs held) with a
known truth.

- The two-tank test model (tests/test_validation_fits.py) from 0.03 for every k: without the
  search it stops at a second optimum (k2 and k3 swapping roles); with it, it reaches the
  optimum of a good start, the truth within its errors.
- ``--init STATE=VALUE`` / ``--fix STATE`` and STATE_BOUNDS.
- A model whose ode or output value, or derivative, is NaN or infinite somewhere along the
  record is refused in one line naming the file, the function, the state or output, the
  variable and the time; nothing is written.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.errors import InputError
from heli_id.io.csv import write_csv
from heli_id.workflows.runner import run_experiment

from conftest import within, write
from test_greybox_model import MODEL, simulate_truth
from test_validation_fits import TANK, TANK_TRUTH, TANK_X0, tank_record

FAR = {"k1": 0.03, "k2": 0.03, "k3": 0.03}
#: the tanks' model file starting every k at 0.03 (its own start, not an --init beside it)
FAR_TANK = TANK.replace('"value": 0.1, "lower"', '"value": 0.03, "lower"')


@pytest.fixture(scope="module")
def tanks(tmp_path_factory):
    d = tmp_path_factory.mktemp("tanks_global")
    write_csv(d / "est.csv", tank_record(1))
    return {"model": write(d / "tanks.py", TANK), "est": os.fspath(d / "est.csv"), "dir": d,
            "far": write(d / "tanks_far.py", FAR_TANK)}


def _fit(tanks, init=None, **options):
    return run_experiment("greybox", [tanks["est"]], init=init,
                          options={"model": tanks["model"], **options}).result


def test_far_starts_reach_the_optimum_of_a_good_start(tanks):
    """From 0.03 for every k (the model file's start) the start alone stops at a second
    optimum (a higher cost); the global search reaches the good start's optimum (the same
    parameters to a small fraction of their errors), the truth within four standard errors
    and 3 %, and lists the optima."""
    assert FAR_TANK.count('"value": 0.03') == 3
    good = _fit(tanks)
    far = _fit(tanks, model=tanks["far"])
    alone = _fit(tanks, model=tanks["far"], starts=0)
    assert alone.diagnostics["ssr"] > good.diagnostics["ssr"] * 1.02     # a worse optimum
    assert far.diagnostics["ssr"] == pytest.approx(good.diagnostics["ssr"], rel=1e-6)
    for k, v in TANK_TRUTH.items():
        p, q = far.parameters[k], good.parameters[k]
        assert abs(p.value - q.value) < 0.05 * p.stderr, (k, p, q)
        assert within(p.value, v, p.stderr, k=4, rel=0.03), (k, p.value, p.stderr)
    optima = far.diagnostics["optima"]
    assert len(optima) >= 2 and optima[0]["cost"] < optima[-1]["cost"]
    assert optima[0]["cost"] == pytest.approx(0.5 * far.diagnostics["ssr"], rel=1e-6)
    assert {o["origin"] for o in optima} >= {"start"}
    assert any("global search: distinct optima" in n for n in far.notes)


def test_a_far_init_is_one_start_beside_the_models_own(tanks, runner, tmp_path):
    """--init k=1000 for every k (twenty thousand times the truth) replaced the model's start
    and the fit diverged; it is one start beside the model's own, each searched, and the
    better kept: the truth within four standard errors and 3 %, the notes saying which won.
    A better --init wins over a poor own start (the far model file, its search off)."""
    init = {"k1": 1e3, "k2": 1e3, "k3": 1e3}
    r = _fit(tanks, init=init)
    for k, v in TANK_TRUTH.items():
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.03), (k, p.value, p.stderr)
    assert r.diagnostics["starts"]["kept"] == "own" and r.diagnostics["starts"]["init"] == init
    costs = r.diagnostics["starts"]["cost"]
    assert costs["init"] is None or costs["init"] > costs["own"]
    assert any(n.startswith("starts: --init's (k1 = 1000, k2 = 1000, k3 = 1000) beside the "
                            "model's own (k1 = 0.1, k2 = 0.1, k3 = 0.1), each searched: the "
                            "model's own kept") for n in r.notes), r.notes
    poor = _fit(tanks, model=tanks["far"], starts=0)
    good = _fit(tanks, model=tanks["far"], starts=0, init=dict(TANK_TRUTH))
    assert good.diagnostics["starts"]["kept"] == "init"
    assert good.diagnostics["ssr"] < poor.diagnostics["ssr"] / 1.02
    for k, v in TANK_TRUTH.items():
        p = good.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.03), (k, p.value, p.stderr)
    assert any("each searched: --init's kept" in n for n in good.notes), good.notes
    assert "starts" not in _fit(tanks, init={"k4": 0.04}).diagnostics   # a held one: its value
    out = tmp_path / "p.toml"
    res = runner.invoke(cli, ["fit", "greybox", tanks["est"], "--model", tanks["model"],
                              *[a for k, v in init.items() for a in ("--init", f"{k}={v:g}")],
                              "-o", str(out), "--no-report"])
    assert res.exit_code == 0 and out.exists(), (res.output, res.stderr)


def test_the_search_is_deterministic(tanks):
    a = _fit(tanks, model=tanks["far"], starts=3)
    b = _fit(tanks, model=tanks["far"], starts=3)
    assert a.diagnostics["optima"] == b.diagnostics["optima"]


def test_starts_are_bounded(tanks, runner, tmp_path):
    """--starts takes what a lab run can afford (at most MAX_STARTS): above, one line on the
    command line (exit 1, nothing written), and the same refusal from the API, before any
    simulation."""
    from heli_id.kinds.greybox.experiment import MAX_STARTS

    out = tmp_path / "p.toml"
    res = runner.invoke(cli, ["fit", "greybox", tanks["est"], "--model", tanks["model"],
                              "--starts", "100000", "-o", str(out), "--no-report"])
    assert res.exit_code == 1, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert f"'starts' = 100000: must be from 0 to {MAX_STARTS}" in err, err
    assert not out.exists()
    with pytest.raises(InputError, match="'starts' = -1: must be from 0 to"):
        _fit(tanks, starts=-1)
    assert 8 < MAX_STARTS <= 1000


def test_initial_states_start_and_hold(tanks, runner):
    """--init h1=… starts the estimate (it comes back near the truth), --fix h1 holds it there
    exactly; an unknown state, a start beyond STATE_BOUNDS refused in one line."""
    r = _fit(tanks, init={"h1": 3.0, "x0.h2": 6.5}, starts=0)
    x0 = r.diagnostics["initial_states"][0]
    assert x0["h1"] == pytest.approx(TANK_X0[0], rel=0.05)
    assert x0["h2"] == pytest.approx(TANK_X0[1], abs=0.05)
    held = _fit(tanks, init={"h1": 3.0}, fix="h1", starts=0)
    assert held.diagnostics["initial_states"][0]["h1"] == 3.0
    assert held.diagnostics["ssr"] > r.diagnostics["ssr"]
    with pytest.raises(InputError, match=r"--init h3: .*it starts h1, h2"):
        _fit(tanks, init={"h3": 1.0})
    bounded = write(tanks["dir"] / "bounded.py",
                    TANK + '\nSTATE_BOUNDS = {"h1": (0.0, 10.0), "h2": {"lower": 0.0}}\n')
    with pytest.raises(InputError, match=r"--init h1=12 lies outside its bounds \[0, 10\]"):
        run_experiment("greybox", [tanks["est"]], init={"h1": 12.0},
                       options={"model": bounded})
    # the bound holds the estimate: h1 bounded above below its truth ends at the bound
    tight = write(tanks["dir"] / "tight.py", TANK + '\nSTATE_BOUNDS = {"h1": (0.0, 3.5)}\n')
    r = run_experiment("greybox", [tanks["est"]], options={"model": tight, "starts": 0}).result
    assert r.diagnostics["initial_states"][0]["h1"] == pytest.approx(3.5, abs=1e-6)
    bad = write(tanks["dir"] / "badb.py", TANK + '\nSTATE_BOUNDS = {"h9": (0, 1)}\n')
    res = runner.invoke(cli, ["fit", "greybox", tanks["est"], "--model", bad, "--no-report"])
    assert res.exit_code == 1 and "STATE_BOUNDS names 'h9'" in res.stderr


DRAIN = '''
import casadi as ca
STATES = ["x"]
INPUTS = ["u"]
OUTPUTS = ["x"]
PARAMETERS = {"k": {"value": 0.5, "lower": 0.0}, "b": {"value": 1.0}}
def ode(x, u, p):
    return ca.vertcat(-p["k"] * ca.sqrt(x[0]) + p["b"] * u[0])
'''


def _drain_csv(path, x0=0.0):
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(0)
    n, dt = 300, 0.05
    u = np.repeat(rng.uniform(0.2, 1.0, n // 30 + 1), 30)[:n]
    x, X = x0, np.zeros(n)
    for k in range(n):
        X[k] = x
        x = solve_ivp(lambda t, s: [-0.5 * np.sqrt(max(s[0], 0.0)) + u[k]], (0, dt), [x],
                      rtol=1e-10).y[0, -1]
    write_csv(path, {"t [s]": np.arange(n) * dt, "u": u, "x": X + 0.002 * rng.normal(size=n)})
    return os.fspath(path)


def _refused(runner, tmp_path, data, model, *args):
    out = tmp_path / "p.toml"
    res = runner.invoke(cli, ["fit", "greybox", data, "--model", model, "-o", str(out),
                              *args])
    assert res.exit_code == 1, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"heli-id: error: {model}: ")
    assert not out.exists() and not out.with_suffix(".pdf").exists()
    return err


def test_an_infinite_derivative_from_rest_is_refused(runner, tmp_path):
    """-k·sqrt(x) from rest: the value is finite (0), its derivative in x is not."""
    model = write(tmp_path / "drain.py", DRAIN)
    err = _refused(runner, tmp_path, _drain_csv(tmp_path / "d.csv"), model, "--x0", "zero")
    assert "ode's derivative of 'x' with respect to 'x' is -inf at t = 0 s" in err, err
    # started from a level the data give, the same model fits (the truth k = 0.5, b = 1)
    r = run_experiment("greybox", [os.fspath(tmp_path / "d.csv")], init={"x": 0.05},
                       options={"model": model, "x0": "zero", "starts": 0}).result
    for k, v in {"k": 0.5, "b": 1.0}.items():
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.05), (k, p)


def test_a_nan_later_in_the_record_is_refused_with_its_time(runner, tmp_path):
    """sqrt of a tank level that drains below 0 in the simulation from the start: the time
    named is where it happens, not the start."""
    model = write(tmp_path / "tank.py", TANK.replace("ca.sqrt(ca.fmax(h, 0) + 1e-3)",
                                                     "ca.sqrt(h)"))
    cols = tank_record(3)
    cols["u [V]"] = np.where(np.arange(cols["u [V]"].size) < 200, 0.0, cols["u [V]"])
    write_csv(tmp_path / "drain.csv", cols)
    err = _refused(runner, tmp_path, os.fspath(tmp_path / "drain.csv"), model,
                   "--init", "h1=4", "--init", "h2=7", "--init", "k1=0.2")
    assert "ode gives nan for 'h1'" in err, err
    t = float(err.split(" t = ")[1].split(" s ")[0])
    assert 0 < t < 800, err


def test_an_output_nan_is_refused_naming_the_output(files_pend, runner, tmp_path):
    """An output sqrt(θ + 0.25) of a pendulum started at θ = 0.3 (not read from the data
    through that output: --init), which swings below θ = −0.25."""
    text = MODEL + "\ndef output(x, u, p):\n    return ca.vertcat(ca.sqrt(x[0] + 0.25), x[2])\n"
    model = write(tmp_path / "pend_out.py", text)
    err = _refused(runner, tmp_path, files_pend, model, "--init", "theta=0.3")
    assert "output gives nan for 'theta'" in err, err
    t = float(err.split(" t = ")[1].split(" s ")[0])
    assert t > 0, err


@pytest.fixture(scope="module")
def files_pend(tmp_path_factory):
    d = tmp_path_factory.mktemp("pend")
    write_csv(d / "est.csv", {("t [s]" if k == "t" else k): v
                              for k, v in simulate_truth(1).items()})
    return os.fspath(d / "est.csv")


def test_cli_starts_option(tanks, runner):
    res = runner.invoke(cli, ["fit", "greybox", tanks["est"], "--model", tanks["model"],
                              "--starts", "2", "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["diagnostics"]["optima"][0]["cost"] == pytest.approx(
        0.5 * doc["diagnostics"]["ssr"], rel=1e-6)
    res = runner.invoke(cli, ["fit", "greybox", tanks["est"], "--model", tanks["model"],
                              "--starts", "-1", "--no-report"])
    assert res.exit_code == 1 and "option 'starts' = -1: must be from 0 to" in res.stderr


def test_an_estimated_initial_state_never_loses_to_a_fixed_one(tanks, monkeypatch):
    """Validation records that start far from the estimation record's state, or saturated:
    --validate-x0 estimate is at least as good as zero and as the fit's own state on each."""
    import test_validation_fits as tv

    vals = []
    for i, x0 in enumerate(((9.0, 12.0), (0.5, 1.0), (TANK_X0[0], TANK_X0[1]))):
        monkeypatch.setattr(tv, "TANK_X0", x0)
        write_csv(tanks["dir"] / f"v{i}.csv", tv.tank_record(5 + i))
        vals.append(os.fspath(tanks["dir"] / f"v{i}.csv"))
    rmse = {}
    for mode in ("estimate", "fit", "zero"):
        r = _fit(tanks, starts=0, validate=vals, validate_x0=mode)
        rmse[mode] = [v["rmse"]["y"] for v in r.diagnostics["validation"]]
    for e, f, z in zip(rmse["estimate"], rmse["fit"], rmse["zero"]):
        assert e <= f * (1 + 1e-9) and e <= z * (1 + 1e-9), rmse
        assert e == pytest.approx(0.03, rel=0.2)          # the sensor noise: it converged
