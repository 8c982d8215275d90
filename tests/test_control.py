"""Closed loops (manual 3.11.2, 5.1.3): the discrete PID against closed forms, saturation and
anti-windup, derivative on the output; the virtual rig's two-loop log reproduced with the true
parameters; controller files and their refusals; simulate with a controller."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.simulation.control import Loop, PidState, closed_loop, load_controller, pid_step
from heli_id.errors import InputError
from heli_id.simulation.plants import LinearPlant

TAU, GAIN, TS = 0.5, 2.0, 0.01


def first_order():
    """ẋ = (−x + b·u)/τ, y = x."""
    return LinearPlant(np.array([[-1 / TAU]]), np.array([[GAIN / TAU]]), np.eye(1),
                       np.zeros((1, 1)), [0.0], [0.0], [0.0], TS, ["u"], ["y"])


def step_log(n=800, k0=10, w=1.0):
    t = np.arange(n) * TS
    return t, {"w": np.where(np.arange(n) >= k0, w, 0.0)}


def test_proportional_loop_matches_its_closed_form():
    """P control of an exactly discretised first-order plant: y_k = y∞·(1 − λ^(k−k0)) with
    λ = a − (1 − a)·b·K, y∞ = b·K·w/(1 + b·K), a = e^(−Ts/τ)."""
    K, k0 = 1.5, 10
    t, sig = step_log(k0=k0)
    out = closed_loop(first_order(), [Loop("p", "u", "y", "w", K, TS)], t, sig)
    a = math.exp(-TS / TAU)
    lam = a - (1 - a) * GAIN * K
    k = np.arange(t.size) - k0
    expect = np.where(k > 0, GAIN * K / (1 + GAIN * K) * (1 - lam ** np.clip(k, 0, None)), 0.0)
    np.testing.assert_allclose(out["y"], expect, atol=1e-12)


def test_pi_loop_removes_the_error_and_follows_the_recursion():
    K, Ti = 1.0, 0.3
    t, sig = step_log()
    out = closed_loop(first_order(), [Loop("pi", "u", "y", "w", K, TS, Ti=Ti)], t, sig)
    assert out["y"][-1] == pytest.approx(1.0, abs=1e-6)
    # the same loop written out by hand: u_k = K·e_k + Σ K·Ts/Ti·e_j
    a = math.exp(-TS / TAU)
    y, I, ys = 0.0, 0.0, []
    for w in sig["w"]:
        ys.append(y)
        e = w - y
        I += K * TS / Ti * e
        y = a * y + (1 - a) * GAIN * (K * e + I)
    np.testing.assert_allclose(out["y"], ys, atol=1e-12)


def test_saturation_and_anti_windup():
    lp = Loop("pi", "u", "y", "w", 2.0, TS, Ti=0.1, u_min=-0.2, u_max=0.2)
    t, sig = step_log(n=400)
    free = closed_loop(first_order(), [lp], t, sig)
    assert np.max(free["u"]) == pytest.approx(0.2) and np.min(free["u"]) >= -0.2
    # the integral runs on while saturated without anti-windup, and stops with it
    s, s_aw = PidState(0.0, 0.0, 0.0), PidState(0.0, 0.0, 0.0)
    aw = Loop("pi", "u", "y", "w", 2.0, TS, Ti=0.1, u_min=-0.2, u_max=0.2, anti_windup="clamp")
    for _ in range(50):
        _, s = pid_step(lp, s, 1.0, 0.0)
        _, s_aw = pid_step(aw, s_aw, 1.0, 0.0)
    assert s.I == pytest.approx(50 * 2.0 * TS / 0.1 * 1.0) and s_aw.I == 0.0


def test_derivative_acts_on_the_output_not_the_reference():
    lp = Loop("pd", "u", "y", "w", 1.0, TS, Td=0.2, N=10.0)
    s = PidState(0.0, 0.0, 0.0)
    u_ref, s1 = pid_step(lp, s, 1.0, 0.0)               # a reference step: no kick
    assert u_ref == pytest.approx(1.0) and s1.D == 0.0
    u_out, s2 = pid_step(lp, s, 0.0, 0.1)               # an output step: the filtered kick
    kick = -1.0 * 0.2 * 10.0 / (0.2 + 10.0 * TS) * 0.1
    assert s2.D == pytest.approx(kick) and u_out == pytest.approx(-0.1 + kick)
    _, s3 = pid_step(lp, s2, 0.0, 0.1)                  # then it decays by Td/(Td + N·Ts)
    assert s3.D == pytest.approx(kick * 0.2 / (0.2 + 10.0 * TS))


def test_the_virtual_rigs_two_loop_log_with_the_true_parameters(rig, runner, tmp_path):
    f = rig["files"]
    res = runner.invoke(cli, ["validate", f["truth.toml"], f["closed_loop_pid.csv"],
                              "--controller", f["pid.toml"], "--linear", "--json"])
    assert res.exit_code == 0, res.output
    fits = json.loads(res.stdout)["diagnostics"]["fit_percent_by_model"]
    nonlinear = fits["nonlinear model"]
    for signal in ("y_elev", "u1", "y_azim", "u2"):
        assert nonlinear[signal] > 95, (signal, nonlinear)
    linear = next(v for k, v in fits.items() if k.startswith("linearised"))
    assert linear["y_elev"] > 80


def test_each_closed_loop_trace_has_its_error_plot_under_it(rig):
    """Trace, then logged minus simulated for the same models in the same colours, two to a
    page; the error's RMS is what the fit % says it is."""
    from heli_id.workflows.validate import validate_closed_loop

    f = rig["files"]
    v = validate_closed_loop(f["truth.toml"], f["closed_loop_pid.csv"], f["pid.toml"],
                             linear=True)
    assert v.paired and v.document().per_page == 2 and len(v.figures) == 8
    fits = v.diagnostics["fit_percent_by_model"]
    for trace, err in zip(v.figures[::2], v.figures[1::2]):
        assert err.name == trace.name + "_error"
        name = trace.ylabel.split()[0]
        logged = np.asarray(next(s.y for s in trace.series if s.label == "logged"))
        models = [s for s in trace.series if s.label not in ("reference", "logged")]
        assert [s.color for s in models] == [s.color for s in err.series] == ["C2", "C3"]
        for m, e in zip(models, err.series):
            np.testing.assert_allclose(e.y, logged - np.asarray(m.y), atol=1e-12)
            model = next(k for k in fits if m.label.startswith(k))
            nrmse = np.linalg.norm(e.y) / np.linalg.norm(logged - logged.mean())
            assert 100 * (1 - nrmse) == pytest.approx(fits[model][name], abs=1e-6)


def test_controller_file_refusals(rig, tmp_path):
    from heli_id.workflows.validate import validate_closed_loop

    f = rig["files"]
    base = open(f["pid.toml"]).read()
    cases = {"Ti = 3.0": ("Ti = -1.0", "'Ti' = -1.0 must be positive"),
             "N = 5.0": ("N = 0.0", "'N' = 0.0 must be positive"),
             'reference = "w_elev"': ('reference = "w_pitch"', "names column 'w_pitch', which "
                                                                "the log lacks")}
    for old, (new, msg) in cases.items():
        p = tmp_path / "pid.toml"
        p.write_text(base.replace(old, new, 1))
        with pytest.raises(InputError, match=msg):
            validate_closed_loop(f["truth.toml"], f["closed_loop_pid.csv"], str(p))
    p.write_text(base.replace("Ts = 0.01", "Ts = 0.02"))
    with pytest.raises(InputError, match="runs at Ts = 0.02 s but the log is sampled every "
                                         "0.01 s: give --resample"):
        validate_closed_loop(f["truth.toml"], f["closed_loop_pid.csv"], str(p))
    assert len(load_controller(f["pid.toml"])) == 2


@pytest.mark.parametrize("old, new, message", [
    ("Ti = 3.0", "Ti = 3.0\nKp_typo = 3.0", r"pid.toml: loop 1: unknown key 'Kp_typo' \(known "
                                             r"keys: name, input, output, reference, type, K,"),
    ("[[loop]]", "gain = 2\n[[loop]]", r"pid.toml: unknown key 'gain' \(known keys: loop\)"),
])
def test_a_controller_file_with_an_unknown_key_is_refused(rig, tmp_path, old, new, message):
    """A misspelt key (Kp_typo for K) would leave the loop as the file's other keys make it,
    silently: refused, naming the file, the loop and the key."""
    p = tmp_path / "pid.toml"
    p.write_text(open(rig["files"]["pid.toml"]).read().replace(old, new, 1))
    with pytest.raises(InputError, match=message):
        load_controller(str(p))


def test_simulate_a_closed_loop_on_references(rig, runner, tmp_path):
    f = rig["files"]
    t = np.arange(0, 20, 0.01)
    ref = tmp_path / "refs.csv"
    w_e = -0.38 + 0.03 * (t > 5)
    ref.write_text("t,w_elev,w_azim\n" + "".join(f"{a:.2f},{b:.6f},0\n" for a, b in zip(t, w_e)))
    out = tmp_path / "loop.csv"
    res = runner.invoke(cli, ["simulate", f["truth.toml"], str(ref), "--controller", f["pid.toml"],
                              "-o", str(out)])
    assert res.exit_code == 0, res.output
    from heli_id.io.load import load_records

    (r,) = load_records(out)
    assert {"t", "w_elev", "u1", "u2", "y_elev", "y_azim"} <= set(r.columns)
    y = r.signal("y_elev")
    assert abs(y[-1] - w_e[-1]) < abs(y[500] - w_e[-1])      # it moves toward the reference


@pytest.mark.parametrize("extra,why", [
    (["--setup", "standard"], "configuration follows the controller's loops"),
    (["--noise"], "without the sensor model"), (["--seed", "3"], "--seed seeds --noise"),
    (["--from-equilibrium"], "starts the model settled"),
    (["--noise", "--seed", "0"], "--noise, --seed: for an open-loop simulation")])
def test_simulate_refuses_the_open_loop_options_with_a_controller(rig, runner, tmp_path, extra,
                                                                  why):
    """They were taken and ignored (exit 0: no noise in the loop, the setup the loops')."""
    from heli_id import api

    f = rig["files"]
    out = tmp_path / "loop.csv"
    res = runner.invoke(cli, ["simulate", f["truth.toml"], f["closed_loop_pid.csv"],
                              "--controller", f["pid.toml"], "-o", str(out), *extra])
    assert res.exit_code == 1 and not out.exists(), (res.output, res.stderr)
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1 and "not with --controller" in line and why in line
    assert extra[0] in line and "Traceback" not in line
    with pytest.raises(InputError, match="--setup: for an open-loop simulation"):
        api.simulate(f["truth.toml"], f["closed_loop_pid.csv"], controller=f["pid.toml"],
                     setup="standard")
    with pytest.raises(InputError, match="--setup: for an open-loop simulation"):
        api.validate(f["truth.toml"], f["closed_loop_pid.csv"], controller=f["pid.toml"],
                     setup="auto")


def test_typical_with_a_model_file_in_the_loop_is_refused(rig, runner, tmp_path):
    """--typical fills the CE150 model's parameters: with --model it was taken and ignored."""
    f = rig["files"]
    out = tmp_path / "loop.csv"
    for cmd in (["simulate", f["truth.toml"], f["closed_loop_pid.csv"], "-o", str(out)],
                ["validate", f["truth.toml"], f["closed_loop_pid.csv"], "--no-report"]):
        res = runner.invoke(cli, [*cmd, "--controller", f["pid.toml"], "--model", "ce150",
                                  "--typical"])
        assert res.exit_code == 1 and not out.exists(), (res.output, res.stderr)
        assert "--typical fills the CE150 model's missing parameters: not with --model" \
            in res.stderr.strip() and len(res.stderr.strip().splitlines()) == 1


def test_a_zero_derivative_time_is_a_pi_loop_and_a_zero_integral_time_is_refused(rig, tmp_path):
    """Td = 0.0 was refused ('must be positive') while leaving Td out ran as PI: both are the
    same PI loop now (same simulated loop, sample for sample); Td < 0 and Ti = 0 (an infinite
    integral gain, K·Ts/Ti) stay refused, Ti = 0 saying to leave Ti out for no integral."""
    import re

    from heli_id.workflows.validate import validate_closed_loop

    f = rig["files"]
    base = open(f["pid.toml"]).read()
    zero, left_out = tmp_path / "td0.toml", tmp_path / "pi.toml"
    zero.write_text(re.sub(r"\nTd = [^\n]*", "\nTd = 0.0", base))
    left_out.write_text(re.sub(r"\nTd = [^\n]*", "", base))
    assert [lp.Td for lp in load_controller(zero)] == [0.0, 0.0]
    a = validate_closed_loop(f["truth.toml"], f["closed_loop_pid.csv"], str(zero))
    b = validate_closed_loop(f["truth.toml"], f["closed_loop_pid.csv"], str(left_out))
    assert a.diagnostics["fit_percent_by_model"] == b.diagnostics["fit_percent_by_model"]
    for old, new, msg in (("Td", "Td = -0.5", "'Td' = -0.5 must be 0 \\(no derivative action"),
                          ("Ti", "Ti = 0.0", "'Ti' = 0.0 must be positive")):
        p = tmp_path / "bad.toml"
        p.write_text(re.sub(rf"\n{old} = [^\n]*", "\n" + new, base, count=1))
        with pytest.raises(InputError, match=msg):
            load_controller(p)


def test_a_closed_loop_simulations_reference_is_headed_in_its_outputs_unit(rig, runner,
                                                                          tmp_path):
    """The reference column was headed 'w_elev [1]' though it is compared with y_elev [MU]."""
    f = rig["files"]
    t = np.arange(0, 2, 0.01)
    ref = tmp_path / "refs.csv"
    ref.write_text("t,w_elev,w_azim\n" + "".join(f"{a:.2f},-0.38,0\n" for a in t))
    out = tmp_path / "loop.csv"
    res = runner.invoke(cli, ["simulate", f["truth.toml"], str(ref), "--controller",
                              f["pid.toml"], "-o", str(out)])
    assert res.exit_code == 0, res.output
    header = next(line for line in out.read_text().splitlines() if not line.startswith("#"))
    assert {"w_elev [MU]", "w_azim [MU]", "y_elev [MU]"} <= set(header.split(",")), header


def test_a_compared_model_without_a_loops_input_is_named(rig, runner, tmp_path):
    """--compare tf.toml (u1 -> y_elev only) beside a two-loop controller failed with "loop
    'azimuth': the model has no input 'u2'", without saying which model: it names the file."""
    f = rig["files"]
    tf = tmp_path / "tf.toml"
    res = runner.invoke(cli, ["fit", "tf", f["arx_prbs.csv"], "--input", "u1", "--output",
                              "y_elev", "--poles", "2", "--zeros", "0", "-o", str(tf),
                              "--no-report"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["validate", f["truth.toml"], f["closed_loop_pid.csv"],
                              "--controller", f["pid.toml"], "--compare", str(tf)])
    assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1, res.output
    assert f"loop 'azimuth': the model of {tf} has no input 'u2' (inputs: u1)" in res.stderr
