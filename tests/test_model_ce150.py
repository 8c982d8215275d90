"""The CE150 model definition: equilibrium, linearisation, simulation against an independent
integration, the sampling rules on a textbook system, and the virtual rig's own truth."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from heli_id.models import ce150, linear
from heli_id.cli import cli


def rhs_reference(x, u, P):
    """The spec's equations written out again, independently of the CasADi definition."""
    psi, dpsi, phi, dphi, m1a, m1b, m2a, m2b, r = x
    u1, u2 = u
    u1d, u2d = m1b, m2b
    tau1 = P["a1"] * u1d * abs(u1d) + P["b1"] * u1d
    tau2 = P["a2"] * u2d * abs(u2d) + P["b2"] * u2d
    tau_r = P["K_r"] * (P["T0r"] / P["Tpr"] * u1 + (1 - P["T0r"] / P["Tpr"]) * r)
    return np.array([
        dpsi,
        (tau1 - P["B_elev"] * dpsi - P["tau_g"] * math.sin(psi)
         - P["K_gyro"] * dphi * u1 * math.cos(psi)) / P["I_elev"],
        dphi,
        (tau2 - P["B_azim"] * dphi - tau_r) / P["I_azim"],
        (u1 - m1a) / P["T1"], (m1a - m1b) / P["T1"],
        (u2 - m2a) / P["T2"], (m2a - m2b) / P["T2"],
        (u1 - r) / P["Tpr"],
    ])


def _f(vals, x, u, config=ce150.STANDARD):
    return np.array(ce150.dynamics(config)(x, u, ce150.param_vector(vals), [0, 0])[0]).ravel()


def test_equilibrium_satisfies_the_model():
    for kw in ({"u1": 0.4}, {"elev": 0.7}):
        eq = ce150.equilibrium(ce150.TYPICAL, **kw)
        np.testing.assert_allclose(_f(ce150.TYPICAL, eq["x"], eq["u"]), 0, atol=1e-12)
    eq = ce150.equilibrium(ce150.TYPICAL, elev=0.7)
    assert eq["elev"] == pytest.approx(0.7)
    # the side rotor cancels the reaction torque's steady value
    t2 = ce150.tau_static(ce150.TYPICAL["a2"], ce150.TYPICAL["b2"], eq["u2"])
    assert t2 == pytest.approx(ce150.TYPICAL["K_r"] * eq["u1"])


def test_unreachable_setpoint_is_refused():
    from heli_id.errors import InputError

    with pytest.raises(InputError, match="pass the vertical"):
        ce150.equilibrium(ce150.TYPICAL, u1=1.0)


def test_linearisation_matches_finite_differences():
    vals = dict(ce150.TYPICAL)
    eq = ce150.equilibrium(vals, u1=0.45)
    x0 = eq["x"] + np.array([0.05, 0.1, 0.3, 0.2, 0.01, -0.02, 0.01, 0.02, 0.0])  # off-equilibrium too
    A, B, C, D = ce150.linearize(vals, x0, eq["u"])
    h = 1e-6
    Afd = np.column_stack([(_f(vals, x0 + h * e, eq["u"]) - _f(vals, x0 - h * e, eq["u"])) / (2 * h)
                           for e in np.eye(9)])
    Bfd = np.column_stack([(_f(vals, x0, eq["u"] + h * e) - _f(vals, x0, eq["u"] - h * e)) / (2 * h)
                           for e in np.eye(2)])
    np.testing.assert_allclose(A, Afd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, Bfd, rtol=1e-6, atol=1e-6)
    # the elevation pendulum's poles: I s² + B s + τg cos ψ̄
    res = ce150.analyse(vals, u1=0.45).summary
    I, Bp, tg = vals["I_elev"], vals["B_elev"], vals["tau_g"]
    expect = np.roots([I, Bp, tg * math.cos(res["setpoint"]["elev"])])
    poles = np.array([complex(*p) for p in res["poles"]])
    for p in expect:
        assert np.min(np.abs(poles - p)) < 1e-9


def test_simulation_matches_independent_integration():
    vals = dict(ce150.TYPICAL)
    dt = 0.01
    t = np.arange(0, 8, dt)
    u = np.column_stack([0.4 + 0.2 * (t > 2) - 0.3 * (t > 5), 0.1 * (t > 1)])
    x0 = np.array([0.2, 0, 0, 0, 0.3, 0.3, 0, 0, 0.3])
    X, Y = ce150.simulate(vals, t, u, x0=x0, config=ce150.STANDARD, substeps=8)
    # zero-order-hold input: integrate sample by sample
    x = x0.copy()
    ref = [x0]
    for k in range(t.size - 1):
        sol = solve_ivp(lambda _t, xx: rhs_reference(xx, u[k], vals), (0, dt), x,
                        rtol=1e-12, atol=1e-12, method="DOP853")
        x = sol.y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    assert np.max(np.abs(X - ref)) < 1e-6
    np.testing.assert_allclose(Y[:, 0], vals["k_elev"] * X[:, 0] + vals["y_elev0"])


def test_sampling_rules_on_a_textbook_second_order_system():
    wn, zeta = 2.0, 0.6
    tf = {"num": [wn ** 2], "den": [1, 2 * zeta * wn, wn ** 2],
          "zeros": np.array([]), "poles": np.roots([1, 2 * zeta * wn, wn ** 2]), "gain": wn ** 2}
    r = linear.sampling_rules(tf)
    # |G(jω)| = 3 % of its peak, the resonance Mr = 1/(2ζ√(1 − ζ²)) for ζ < 1/√2
    mag = lambda w: wn ** 2 / abs(complex(wn ** 2 - w ** 2, 2 * zeta * wn * w))
    peak = 1 / (2 * zeta * math.sqrt(1 - zeta ** 2))
    w3 = brentq(lambda w: mag(w) - 0.03 * peak, wn, 100 * wn)
    assert r["bode_nyquist_rad_s"] == pytest.approx(w3, rel=5e-3)
    assert r["bode_Ts_s"] == pytest.approx(math.pi / w3, rel=5e-3)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = lambda t: 1 - math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                                  * math.sin(wd * t))
    tr = brentq(lambda t: y(t) - 0.9, 1e-6, 3 / wn) - brentq(lambda t: y(t) - 0.1, 1e-6, 3 / wn)
    assert r["rise_time_s"] == pytest.approx(tr, rel=2e-3)
    assert r["step_Ts_range_s"] == pytest.approx([tr / 10, tr / 4], rel=2e-3)


def test_virtual_rig_reproduces_its_own_steady_states(rig):
    from heli_id.io.load import load_records
    from heli_id.solvers import find_steady_levels

    t = rig["truth"]
    (rec,) = load_records(rig["files"]["motor_static.csv"])
    tg = t["tau_g"] + rec.meta["delta_m"] * 9.81 * rec.meta["l0"]
    psi = (rec.signal("y_elev") - t["y_elev0"]) / t["k_elev"]
    for lev in find_steady_levels(rec.signal("t"), rec.signal("u1"), psi):
        if lev.settled:
            expect = math.asin(ce150.tau_static(t["a1"], t["b1"], lev.u) / tg)
            assert abs(lev.y - expect) < 2e-3, (lev.u, lev.y, expect)
    for name in ("body_dynamics_03.csv", "body_dynamics_09.csv"):
        (rec,) = load_records(rig["files"][name])
        u1 = rec.signal("u1")[0]
        tail = (rec.signal("y_elev")[-500:] - t["y_elev0"]) / t["k_elev"]
        expect = math.asin(ce150.tau_static(t["a1"], t["b1"], u1) / t["tau_g"])
        assert abs(tail.mean() - expect) < 2e-3


def test_linearize_simulate_sampling_commands(rig, runner, tmp_path):
    truth = rig["files"]["truth.toml"]
    res = runner.invoke(cli, ["model", "linearize", truth, "--elev", "0.5", "--json",
                              "-o", str(tmp_path / "lin.mat")])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert {"A", "B", "C", "D", "states", "inputs", "outputs", "setpoint", "poles",
            "transfer"} <= set(doc)
    assert np.asarray(doc["A"]).shape == (9, 9) and doc["setpoint"]["elev"] == pytest.approx(0.5)
    assert all(len(p) == 2 for p in doc["poles"])
    from scipy.io import loadmat

    mat = loadmat(tmp_path / "lin.mat")
    np.testing.assert_allclose(mat["A"], doc["A"])
    inputs = tmp_path / "in.csv"
    inputs.write_text("t,u1,u2\n" + "".join(f"{k * 0.01:.2f},0.4,0.05\n" for k in range(300)))
    res = runner.invoke(cli, ["simulate", truth, str(inputs), "-o", str(tmp_path / "out.csv"),
                              "--from-equilibrium", "--noise"])
    assert res.exit_code == 0, res.output
    from heli_id.io.load import load_records

    (out,) = load_records(tmp_path / "out.csv")
    assert out.n == 300 and {"y_elev", "y_azim", "elev"} <= set(out.columns)
    res = runner.invoke(cli, ["sampling", truth, "--u1", "0.4", "--json", "--report",
                              str(tmp_path / "s.pdf")])
    assert res.exit_code == 0, res.output
    rules = json.loads(res.stdout)["sampling"]
    assert set(rules) == {"y_elev/u1", "y_elev/u2", "y_azim/u1", "y_azim/u2"}
    assert rules["y_elev/u1"]["bode_Ts_s"] > 0
    assert (tmp_path / "s.pdf").read_bytes()[:4] == b"%PDF"
    # a file without the dynamics is refused, naming what is missing
    cal = tmp_path / "cal.toml"
    runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"], "-o",
                        str(cal), "--no-report"])
    res = runner.invoke(cli, ["model", "linearize", str(cal)])
    assert res.exit_code == 1 and "needs tau_g" in res.stderr


def test_coarsely_sampled_inputs_are_integrated_with_the_substeps_the_model_needs(rig, runner,
                                                                               tmp_path):
    """Inputs logged every 5 s (and held between samples, as a log means) are simulated with
    as many RK4 substeps as the fastest dynamics need: the outputs at the coarse times are the
    fine-grid simulation's, never NaN (4 substeps per 5 s sample diverged)."""
    from heli_id import api

    truth = rig["files"]["truth.toml"]
    t = np.arange(0.0, 200.0 + 1e-9, 5.0)
    u1 = np.where((t // 40) % 2 == 0, 0.3, 0.45)
    inputs = tmp_path / "coarse.csv"
    inputs.write_text("t,u1,u2\n" + "".join(f"{a:g},{b:g},0.1\n" for a, b in zip(t, u1)))
    res = runner.invoke(cli, ["simulate", truth, str(inputs), "-o", str(tmp_path / "o.csv")])
    assert res.exit_code == 0, res.output
    coarse = api.simulate(truth, inputs).columns
    assert np.all(np.isfinite(coarse["y_elev"])) and np.all(np.isfinite(coarse["y_azim"]))
    vals = {k: v for k, v in rig["truth"].items() if k in ce150.PARAMS}
    fine_t = np.arange(0.0, 200.0 + 1e-9, 0.01)
    held = np.column_stack([np.repeat(u1, 500)[:fine_t.size], np.full(fine_t.size, 0.1)])
    _, Y = ce150.simulate(vals, fine_t, held, substeps=4)
    at = np.round(t / 0.01).astype(int)
    for i, name in enumerate(("y_elev", "y_azim")):
        np.testing.assert_allclose(coarse[name], Y[at, i], rtol=1e-4, atol=1e-5)


def _with_value(path, tmp_path, key: str, value: str):
    import re

    text = open(path).read()
    out = tmp_path / f"{key}_{value}.toml"
    out.write_text(re.sub(rf"(\[parameters\.{key}\]\nvalue = )[^\n]*", rf"\g<1>{value}", text,
                          count=1))
    return str(out)


def test_a_parameter_that_overflows_the_linearisation_is_refused_by_name(rig, runner, tmp_path):
    """I_elev = 1e-300 kg·m² (positive, so read) makes ψ'' = τ/I overflow the transfer
    functions: linearize and sampling refuse in one line naming the file and I_elev (they ended
    in a traceback), simulate too (it wrote rows of NaN)."""
    bad = _with_value(rig["files"]["truth.toml"], tmp_path, "I_elev", "1e-300")
    inputs = tmp_path / "in.csv"
    inputs.write_text("t,u1,u2\n" + "".join(f"{k * 0.01:.2f},0.4,0.05\n" for k in range(300)))
    for args in (["model", "linearize", bad], ["model", "linearize", bad, "--json"],
                 ["sampling", bad], ["simulate", bad, str(inputs), "-o",
                                     str(tmp_path / "o.csv")]):
        res = runner.invoke(cli, args)
        assert res.exit_code == 1, (args, res.output)
        assert res.stdout == "" and len(res.stderr.strip().splitlines()) == 1, res.output
        assert bad in res.stderr and "I_elev = 1e-300 kg*m^2 is out of range" in res.stderr
    assert not (tmp_path / "o.csv").exists()
