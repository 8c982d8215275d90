"""fit ss's structure: per-output (each output its own modes) against coupled (modes shared),
chosen by whether the record shows a mode in a second output (``--structure auto``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from heli_id.cli import cli
from heli_id.kinds.ss import zoh
from heli_id.kinds.ss import subspace as sub
from heli_id.kinds.ss.fit import fit_ss, split_order

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "real" / "heli2dof-lab"
needs_real = pytest.mark.skipif(not (REAL / "pitch_may19_1.csv").exists(),
                                reason="../shared/real/heli2dof-lab absent")


def assert_poles_hold(poles, true, rel: float) -> None:
    """Every fitted pole (dicts of re, im, re_se, im_se) within 3 standard errors of the
    nearest true pole and within ``rel`` of it (an integrator: within 3 standard errors)."""
    for p in poles:
        s = complex(p["re"], p["im"])
        t = true[np.argmin(np.abs(true - s))]
        assert abs(s.real - t.real) < 3 * p["re_se"] + 1e-9
        assert abs(s.imag - t.imag) < 3 * p["im_se"] + 1e-9
        if abs(t) > 0:
            assert abs(s - t) < rel * abs(t)


def test_split_order_is_even_and_gives_the_odd_state_where_it_helps():
    assert split_order(4, [0.0, 0.0]) == [2, 2]
    assert split_order(5, [0.3, 1.2]) == [2, 3]
    assert split_order(7, [2.0, 0.1, 0.5]) == [3, 2, 2]


def steps_record(A, B, C, Ts: float, N: int, rng, span=(1.0, 4.0), levels=None):
    """A record of ẋ = Ax + Bu, y = Cx (exact ZOH) driven by held random steps (each held
    ``span`` seconds, its level drawn from ``levels``, else uniform in ±1), from rest, noise
    2 % of each output's spread: (u, y)."""
    u = np.zeros((N, B.shape[1]))
    for j in range(B.shape[1]):
        k = 0
        while k < N:
            held = int(rng.uniform(*span) / Ts)
            u[k:k + held, j] = rng.choice(levels) if levels is not None else rng.uniform(-1, 1)
            k += held
    Ad, Bd = zoh(A, B, Ts)
    y = sub.simulate(sub.Discrete(Ad, Bd, C, np.zeros((C.shape[0], B.shape[1]))), u)
    return u, y + 0.02 * y.std(axis=0) * rng.standard_normal(y.shape)


def _decoupled_record(seed: int, N: int = 3000, Ts: float = 0.05):
    """Output 1 a damped pendulum (ωn 1.5 rad/s, ζ 0.3), output 2 an integrator behind a lag
    (−0.8 1/s), both driven by both inputs (steps held 1–4 s), noise 2 % of each output."""
    A = np.zeros((4, 4))
    A[0, 1], A[1, 0], A[1, 1] = 1.0, -2.25, -0.9
    A[2, 3], A[3, 3] = 1.0, -0.8
    B = np.array([[0.0, 0.0], [1.2, -0.4], [0.0, 0.0], [0.3, 0.9]])
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    u, y = steps_record(A, B, C, Ts, N, np.random.default_rng(seed), levels=[-1.0, 1.0])
    return A, u, y, Ts


def test_a_stable_output_keeps_its_gain_beside_an_integrating_one():
    """static_gain over the modes each input drives and each output reads: the pendulum's
    b/ωn² beside an axis with a pole at the origin (whose gains are infinite), continuous
    and discrete; an output that reads the integrator too has an infinite gain."""
    from heli_id.kinds import ss

    A = np.zeros((4, 4))
    A[0, 1], A[1, 0], A[1, 1] = 1.0, -2.25, -0.9      # the pendulum
    A[2, 3], A[3, 3] = 1.0, -0.8                       # an integrator behind a lag
    B = np.array([[0.0, 0.0], [1.2, -0.4], [0.0, 0.0], [0.3, 0.9]])
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    D = np.zeros((2, 2))
    S = ss.Setup(n=4, m=2, l=2, Ts=0.05)
    G = ss.static_gain(ss.Model(setup=S, A=A, B=B, C=C, D=D))
    np.testing.assert_allclose(G[0], np.array([1.2, -0.4]) / 2.25, rtol=1e-12)
    assert np.all(np.isinf(G[1]))
    Ad, Bd = zoh(A, B, 0.05)
    Sd = ss.Setup(n=4, m=2, l=2, Ts=0.05, continuous=False)
    Gd = ss.static_gain(ss.Model(setup=Sd, A=Ad, B=Bd, C=C, D=D))
    np.testing.assert_allclose(Gd[0], G[0], rtol=1e-9)
    assert np.all(np.isinf(Gd[1]))
    C2 = C.copy()
    C2[0, 2] = 1e-3                                    # the pendulum's output reads the axis
    assert np.all(np.isinf(ss.static_gain(ss.Model(setup=S, A=A, B=B, C=C2, D=D))[0]))


def test_auto_takes_per_output_on_outputs_with_modes_of_their_own():
    """Two outputs with no mode in common (a pendulum, an integrating axis): the coupled fit
    shows no mode in a second output beyond 3 stderr, so auto gives the per-output model; its
    poles hold the truth within 3 standard errors and 1 % (the integrator within 3 se)."""
    A, u, y, Ts = _decoupled_record(4)
    f = fit_ss([(u, y)], [4], names_in=["u1", "u2"], names_out=["y1", "y2"],
               units=(["V", "V"], ["rad", "rad"]), Ts=Ts, continuous=True, pem=False, x0=True,
               offset=False, direct=False)
    assert f.structure == "per-output" and f.shared == []
    assert_poles_hold(f.poles, np.linalg.eigvals(A), rel=0.01)
    assert min(f.fit_percent) > 97
    # the pendulum's static gains are finite beside the integrating axis (b/ωn²), and hold
    # the truth; the integrating axis's (its pole at 0 within its error) are undetermined
    true = np.array([1.2, -0.4]) / 2.25
    assert np.all(np.isfinite(f.gain_se[0]))
    assert np.all(~np.isfinite(f.gain[1]) | (f.gain_se[1] > np.abs(f.gain[1])))
    assert np.all(np.abs(f.gain[0] - true) < 3 * f.gain_se[0])
    np.testing.assert_allclose(f.gain[0], true, rtol=0.03)


def test_fit_ss_per_output_discrete_on_two_records(tmp_path):
    """The command on two records of the decoupled system, discrete time, per-output asked
    for: the discrete poles mapped to s = ln z / Ts hold the truth within 3 standard errors
    and 2 % (the integrator within 3 se); the orders table shows the joint fit; an order
    below the number of outputs is refused in one line."""
    from heli_id.io.csv import write_csv

    files, noise = [], []
    for seed in (5, 6):
        A, u, y, Ts = _decoupled_record(seed, N=1500)
        noise.append(0.02 * y.std(axis=0))          # steps_record's noise: 2 % of the spread
        path = tmp_path / f"rec{seed}.csv"
        write_csv(path, {"t": np.arange(u.shape[0]) * Ts, "u1": u[:, 0], "u2": u[:, 1],
                         "y1": y[:, 0], "y2": y[:, 1]}, {})
        files.append(str(path))
    base = ["fit", "ss", *files, "--input", "u1", "--input", "u2", "--output", "y1",
            "--output", "y2", "--structure", "per-output", "--time", "discrete", "--json",
            "--no-report"]
    d = _cli_json(base + ["--order", "4"])
    assert d["structure"] == "per-output" and d["time"] == "discrete"
    # each output's RMSE in its own unit is the noise's (the weighted fit's rmse is ~1)
    np.testing.assert_allclose([d["rmse_outputs"]["y1"], d["rmse_outputs"]["y2"]],
                               np.mean(noise, axis=0), rtol=0.15)
    true = np.linalg.eigvals(A)
    for (re, im), (re_se, im_se) in zip(d["poles_continuous"], d["poles_stderr"]):
        s = complex(re, im)
        t = true[np.argmin(np.abs(true - s))]
        assert abs(s.real - t.real) < 3 * re_se + 1e-9 and abs(s.imag - t.imag) < 3 * im_se + 1e-9
        if abs(t) > 0:
            assert abs(s - t) < 0.02 * abs(t)
    assert d["orders"][0]["fit"] == pytest.approx([d["fit_percent"]["y1"],
                                                   d["fit_percent"]["y2"]])
    res = CliRunner().invoke(cli, base + ["--order", "1"])
    assert res.exit_code == 1
    assert "below the number of outputs" in res.output


def _cli_json(args):
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)["diagnostics"]


@needs_real
def test_ss_beats_the_siso_tf_on_pitch_on_the_2dof_lab_logs(tmp_path):
    """The 2-DOF lab helicopter's pitch log (t ≥ 0.02 s, both voltages, both angles): fit ss
    --order 4 follows pitch better than fit tf --poles 2 --zeros 1 on the record and on the
    other record of that rig (the yaw log, initial state estimated), where the coupled form's
    shared modes carry the yaw angle's drift into pitch."""
    pitch, yaw = str(REAL / "pitch_may19_1.csv"), str(REAL / "yaw_may19_1.csv")
    ss = _cli_json(["fit", "ss", pitch, "--input", "v_pitch", "--input", "v_yaw", "--output",
                    "pitch", "--output", "yaw", "--order", "4", "--t-start", "0.02",
                    "--validate", yaw, "--json", "--no-report"])
    tf = _cli_json(["fit", "tf", pitch, "--input", "v_pitch", "--output", "pitch", "--poles",
                    "2", "--zeros", "1", "--t-start", "0.02", "--validate", yaw, "--json",
                    "--no-report"])
    assert ss["structure"] == "per-output" and ss["refinement"] == "converged"
    assert ss["fit_percent"]["pitch"] > tf["fit_percent"] + 5
    assert ss["validation"][0]["fit_percent"]["pitch"] > tf["validation"][0]["fit_percent"] + 20


@needs_real
def test_ss_pitch_pair_is_fit_tfs_on_the_step_window():
    """On the window MATLAB's session used (t = 0.02 … 12.06 s of the pitch log: the step
    response, a damped oscillation), fit ss --order 4 gives pitch the oscillatory pair fit tf
    --poles 2 --zeros 1 finds there, within 10 % (and within 3 of its standard errors); the
    refinement converges."""
    pitch = str(REAL / "pitch_may19_1.csv")
    window = ["--t-start", "0.02", "--t-end", "12.06", "--json", "--no-report"]
    ss = _cli_json(["fit", "ss", pitch, "--input", "v_pitch", "--input", "v_yaw", "--output",
                    "pitch", "--output", "yaw", "--order", "4", *window])
    tf = _cli_json(["fit", "tf", pitch, "--input", "v_pitch", "--output", "pitch", "--poles",
                    "2", "--zeros", "1", *window])
    assert ss["refinement"] == "converged"
    pair = complex(*max(tf["poles_continuous"], key=lambda p: p[1]))
    assert abs(pair.imag) > 0.5
    poles = [complex(*p) for p in ss["poles_continuous"]]
    k = int(np.argmin([abs(p - pair) for p in poles]))
    se = complex(*ss["poles_stderr"][k])
    assert abs(poles[k] - pair) < 0.1 * abs(pair)
    assert abs(poles[k].real - pair.real) < 3 * se.real + 1e-9
    assert abs(poles[k].imag - pair.imag) < 3 * se.imag + 1e-9


def test_pem_carry_over_compares_simulation_with_simulation(tmp_path):
    """fit ss --criterion pem on a record with a slow coloured disturbance: its own fit % is
    of one-step predictions (far above a simulation's); a second record of the same plant
    validates the simulation near the estimation record's simulation fit
    (``fit_percent_simulation``, which `validate` of the file on its own record repeats), and
    so does not warn that the model does not carry over."""
    from heli_id import api
    from heli_id.io.csv import write_csv
    from test_tf import zoh_record

    files = []
    for seed in (11, 12):
        t, u, y = zoh_record(seed=seed, n=1500, noise=0.0)
        e = np.random.default_rng(seed + 100).standard_normal(t.size)
        d = np.zeros(t.size)
        for k in range(1, t.size):                    # AR(1), φ = 0.97
            d[k] = 0.97 * d[k - 1] + e[k]
        y = y + 0.25 * np.std(y) * d / np.std(d)
        files.append(tmp_path / f"rec{seed}.csv")
        write_csv(files[-1], {"t": t, "u1": u, "y_elev": y})
    fit = api.fit("ss", files[0], input="u1", output="y_elev", order=2, criterion="pem",
                  validate=[str(files[1])])
    d = fit.diagnostics
    assert d["fit_percent_kind"] == "prediction (one step)"
    assert d["fit_percent"] > d["fit_percent_simulation"] + 10
    v = d["validation"][0]["fit_percent"]
    assert abs(v - d["fit_percent_simulation"]) < 10
    assert not [w for w in fit.warnings if "does not carry over" in w], fit.warnings
    fit.to_params(tmp_path / "pem.toml")
    again = api.validate(tmp_path / "pem.toml", files[0])
    assert again.diagnostics["fit_percent"]["y_elev"] == pytest.approx(
        d["fit_percent_simulation"], abs=0.01)
