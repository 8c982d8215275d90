"""fit tf: output-error transfer functions against known truths (an independent ZOH simulation:
scipy's cont2discrete and dlsim), Monte Carlo coverage of the 95 % intervals, the real 2-DOF
lab helicopter's logs against MATLAB tfest's published fits, the default ARX on the same raw
logs, and every refusal."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.errors import FitError, InputError
from heli_id.workflows.runner import run_experiment

from conftest import make_record, within

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "real" / "heli2dof-lab"
needs_real = pytest.mark.skipif(not REAL.exists(), reason="../shared/real/heli2dof-lab absent")

NUM, DEN = [0.5, 2.0], [1.0, 0.8, 4.0]     # (0.5 s + 2)/(s² + 0.8 s + 4)


def zoh_record(seed: int, n: int = 600, T: float = 0.05, noise: float = 0.05, x0=(0.3, 0.0),
               num=NUM, den=DEN):
    """y of num/den for a held random binary input, from the initial state x0 of scipy's
    realisation, plus white output noise: an implementation independent of heli-id's."""
    from scipy.signal import cont2discrete, dlsim, tf2ss

    rng = np.random.default_rng(seed)
    u = np.repeat(np.sign(rng.standard_normal(n // 10)), 10)[:n]
    A, B, C, D = tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, D), T, method="zoh")
    _, y, _ = dlsim((Ad, Bd, Cd, Dd, T), u, x0=np.asarray(x0, float))
    y = y.ravel()
    return np.arange(n) * T, u, y + noise * np.std(y) * rng.standard_normal(n)


def fit_record(t, u, y, **opts):
    rec = make_record({"t": t, "u1": u, "y_elev": y})
    from heli_id import experiments

    return experiments.get("tf").fit([rec], options={"poles": 2, "zeros": 1, **opts})


def test_known_transfer_function_within_its_errors():
    t, u, y = zoh_record(seed=1)
    r = fit_record(t, u, y)
    truth = {"num_0": NUM[0], "num_1": NUM[1], "den_1": DEN[1], "den_2": DEN[2]}
    for k, v in truth.items():
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.05), (k, p, v)
    # y_elev and u1 both in MU: the gain is dimensionless, the units are powers of 1/s
    assert r.parameters["den_2"].unit == "1/s^2" and r.parameters["num_1"].unit == "1/s^2"
    assert r.parameters["num_0"].unit == "1/s"
    poles = np.sort_complex([complex(*p) for p in r.diagnostics["poles_continuous"]])
    np.testing.assert_allclose(poles, np.sort_complex(np.roots(DEN)), rtol=0.03)
    assert r.diagnostics["x0"] == "estimate" and r.diagnostics["fit_percent"] > 90
    # from rest the same record is fitted worse: its initial state is not zero
    r0 = fit_record(t, u, y, x0="zero")
    assert r0.diagnostics["fit_percent"] < r.diagnostics["fit_percent"]


def test_an_input_delay_is_estimated():
    from scipy.signal import cont2discrete, dlsim, tf2ss

    T, n, tau = 0.05, 800, 0.35                 # 7 samples
    rng = np.random.default_rng(4)
    u = np.repeat(np.sign(rng.standard_normal(n // 10)), 10)[:n]
    Ad, Bd, Cd, Dd, _ = cont2discrete(tf2ss(NUM, DEN), T, method="zoh")
    _, y, _ = dlsim((Ad, Bd, Cd, Dd, T), np.r_[np.zeros(7), u[:-7]])
    y = y.ravel() + 0.02 * rng.standard_normal(n)
    r = fit_record(np.arange(n) * T, u, y, delay="estimate", x0="zero", offset="none")
    assert r.diagnostics["delay_s"] == pytest.approx(tau, abs=0.02)
    assert within(r.parameters["den_2"].value, DEN[2], r.parameters["den_2"].stderr, 4, 0.05)
    p = r.parameters["delay"]            # a parameter of the file, with its error, in s
    assert p.unit == "s" and within(p.value, tau, p.stderr, k=4, rel=0.05), p


def test_a_third_order_system_is_found_by_the_factor_sweeps():
    """Three poles (a lightly damped pair and a real pole) and a zero: the factor-by-factor
    multi-start reaches the truth."""
    den = np.polymul([1.0, 0.8, 4.0], [1.0, 1.5])
    t, u, y = zoh_record(seed=12, n=1200, noise=0.03, x0=(0.2, 0.0, 0.0), num=[1.0, 3.0],
                         den=den)
    from heli_id import experiments

    r = experiments.get("tf").fit([make_record({"t": t, "u1": u, "y_elev": y})],
                                  options={"poles": 3, "zeros": 1, "offset": "none"})
    truth = {"num_0": 1.0, "num_1": 3.0, "den_1": den[1], "den_2": den[2], "den_3": den[3]}
    for k, v in truth.items():
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.05), (k, p, v)


def test_a_step_at_the_first_sample_is_fitted_from_rest():
    """A log that starts with the input already stepped (both .mat examples do): constant
    input, but from rest (--x0 zero) it is a step response, and the truth comes back; the
    estimated delay is a parameter of the file, in seconds."""
    t = np.arange(600) * 0.05
    u = np.ones_like(t)
    from scipy.signal import cont2discrete, dlsim, tf2ss

    Ad, Bd, Cd, Dd, _ = cont2discrete(tf2ss(NUM, DEN), 0.05, method="zoh")
    _, y, _ = dlsim((Ad, Bd, Cd, Dd, 0.05), u)
    y = y.ravel() + 0.005 * np.random.default_rng(7).standard_normal(u.size)
    with pytest.raises(InputError, match="or --x0 zero if the record starts at rest"):
        fit_record(t, u, y)
    r = fit_record(t, u, y, x0="zero", offset="none")
    truth = {"num_0": NUM[0], "num_1": NUM[1], "den_1": DEN[1], "den_2": DEN[2]}
    for k, v in truth.items():
        p = r.parameters[k]
        assert within(p.value, v, p.stderr, k=4, rel=0.05), (k, p, v)


def test_coefficients_that_trade_off_with_the_initial_state_are_said():
    """A step at the first sample, fitted with a free initial state: the gain and the initial
    state trade off, and the run says so."""
    from scipy.signal import cont2discrete, dlsim, tf2ss

    T = 0.05
    rng = np.random.default_rng(4)
    Ad, Bd, Cd, Dd, _ = cont2discrete(tf2ss(NUM, DEN), T, method="zoh")
    _, ys, _ = dlsim((Ad, Bd, Cd, Dd, T), np.ones(400))
    ys = ys.ravel() + 0.01 * rng.standard_normal(400)
    u2 = np.ones(400)
    u2[0] = 0.0
    r2 = fit_record(np.arange(400) * T, u2, ys)
    assert any("x0_" in w and "num_" in w for w in r2.warnings), r2.warnings
    from types import SimpleNamespace

    from heli_id.kinds.tf.experiment import nuisance_correlations

    C = np.eye(4)
    C[0, 2] = C[2, 0] = -0.9998                   # AERO's num_0 ~ x0_1
    fake = SimpleNamespace(names=["num_0", "den_1", "x0_0", "x0_1"], correlation=C)
    w = nuisance_correlations(fake, 2)
    assert len(w) == 1 and w[0].startswith("num_0 is hardly separable from x0_0 (ρ = -0.9998)")


def test_one_input_and_a_poor_validation_are_said(tmp_path):
    t, u, y = zoh_record(seed=9)
    rec = make_record({"t": t, "u1": u, "u2": u[::-1].copy(), "y_elev": y})
    from heli_id import experiments

    with pytest.raises(InputError, match="a transfer function has one input"):
        experiments.get("tf").fit([rec], options={"input": "u1,u2", "poles": 2})
    r = run_experiment("tf", [_csv(tmp_path / "est.csv", t, u, y)],
                       options={"poles": 2, "zeros": 1,
                                "validate": _csv(tmp_path / "val.csv", t, u, -y)})
    (v,) = r.result.diagnostics["validation"]
    assert v["fit_percent"] < 0 and v["file"].endswith("val.csv") and v["x0"] == "estimate"
    assert any("does not carry over to" in w and "val.csv" in w for w in r.result.warnings)


def _csv(path, t, u, y) -> str:
    from heli_id.io.csv import write_csv

    write_csv(path, {"t": t, "u1": u, "y_elev": y})
    return str(path)


def _coverage(draws: int):
    hits = {k: 0 for k in ("num_0", "num_1", "den_1", "den_2")}
    truth = {"num_0": NUM[0], "num_1": NUM[1], "den_1": DEN[1], "den_2": DEN[2]}
    for s in range(draws):
        t, u, y = zoh_record(seed=100 + s, n=400, noise=0.1)
        r = fit_record(t, u, y, offset="none")
        for k in hits:
            p = r.parameters[k]
            lo, hi = p.value - 1.96 * p.stderr, p.value + 1.96 * p.stderr
            hits[k] += lo <= truth[k] <= hi
    return {k: v / draws for k, v in hits.items()}


def test_coverage_light():
    cov = _coverage(30)
    assert all(0.8 <= c <= 1.0 for c in cov.values()), cov


@pytest.mark.slow
def test_coverage_full():
    cov = _coverage(300)
    assert all(0.92 <= c <= 0.98 for c in cov.values()), cov


def _coloured_coverage(draws: int):
    """Output disturbance AR(1), φ = 0.8 (correlation length ~ 5 samples; 10 % of the output's
    spread): coverage of the published 95 % intervals (Newey-West: the residuals fail the
    whiteness test) and of the white-noise ones kept in the diagnostics."""
    from scipy.signal import lfilter

    truth = {"num_0": NUM[0], "num_1": NUM[1], "den_1": DEN[1], "den_2": DEN[2]}
    hac, white = {k: 0 for k in truth}, {k: 0 for k in truth}
    for s in range(draws):
        t, u, y = zoh_record(seed=500 + s, n=600, noise=0.0)
        e = lfilter([1.0], [1.0, -0.8], np.random.default_rng(9000 + s).standard_normal(800))[200:]
        r = fit_record(t, u, y + 0.1 * np.std(y) * e / np.std(e), offset="none")
        d = r.diagnostics
        assert d["stderr_kind"].startswith("Newey-West") and any("Newey-West" in n
                                                                 for n in r.notes)
        for k in truth:
            p = r.parameters[k]
            hac[k] += abs(p.value - truth[k]) <= 1.96 * p.stderr
            white[k] += abs(p.value - truth[k]) <= 1.96 * d["stderr_white"][k]
    return ({k: v / draws for k, v in hac.items()}, {k: v / draws for k, v in white.items()})


def test_coloured_disturbance_coverage_light():
    """Before: the white-noise errors alone, which cover about 60 % here."""
    hac, white = _coloured_coverage(20)
    assert 0.85 <= np.mean(list(hac.values())) <= 1.0 and min(hac.values()) >= 0.8, hac
    assert np.mean(list(white.values())) < 0.8, white


@pytest.mark.slow
def test_coloured_disturbance_coverage_full():
    hac, white = _coloured_coverage(200)
    assert all(0.90 <= c <= 0.98 for c in hac.values()), hac


# ----------------------------------------------------------------- refusals
def test_bad_orders_constant_input_and_short_windows(tmp_path):
    t, u, y = zoh_record(seed=2)
    with pytest.raises(InputError, match="needs fewer zeros than poles"):
        fit_record(t, u, y, zeros=2)
    with pytest.raises(InputError, match="is constant: it excites nothing"):
        fit_record(t, np.ones_like(u), y)
    with pytest.raises(InputError, match="too few for a transfer function"):
        fit_record(t[:30], u[:30], y[:30])
    with pytest.raises(InputError, match="--delay 'soon'"):
        fit_record(t, u, y, delay="soon")


def test_an_unstable_result_is_refused():
    T, n = 0.05, 300
    t = np.arange(n) * T
    u = np.ones(n)
    u[:20] = 0.0
    y = np.where(t > 1.0, np.exp(0.8 * (t - 1.0)) - 1.0, 0.0)     # a growing response
    with pytest.raises(FitError, match="unstable"):
        fit_record(t, u, y, poles=1, zeros=0, x0="zero", offset="none")


def test_cli_json_and_nothing_written_on_refusal(runner, tmp_path):
    t, u, y = zoh_record(seed=3)
    p = tmp_path / "step.csv"
    p.write_text("t,u1,y_elev\n" + "".join(f"{a:.4f},{b:g},{c:.6f}\n" for a, b, c in zip(t, u, y)))
    out = tmp_path / "tf.toml"
    res = runner.invoke(cli, ["fit", "tf", str(p), "--poles", "2", "--zeros", "1", "-o", str(out),
                              "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert set(doc["parameters"]) == {"num_0", "num_1", "den_1", "den_2"}
    assert len(doc["matrices"]["den"]["value"]) == 3 and len(doc["matrices"]["num"]["value"]) == 2
    for k in ("fit_percent", "poles_continuous", "zeros_continuous", "x0"):
        assert k in doc["diagnostics"]
    bad = tmp_path / "bad.toml"
    res = runner.invoke(cli, ["fit", "tf", str(p), "--poles", "1", "--zeros", "1", "-o", str(bad)])
    assert res.exit_code == 1 and not bad.exists()


# ----------------------------------------------------------------- real logs
PITCH = dict(input="v_pitch", output="pitch", poles=2, zeros=1, t_start=0.019, t_end=12.061)
YAW = dict(input="v_yaw", output="yaw", poles=2, zeros=0, t_start=0.019)
TFEST = {"pitch": (73.25, [0.04814, 0.04420], [1, 0.5432, 1.2434]),
         "yaw": (99.04, [-0.04106], [1, 0.01358, 0.001220])}


@needs_real
@pytest.mark.parametrize("name, opts, margin", [("pitch", PITCH, 2.0), ("yaw", YAW, 0.0)])
def test_real_logs_beat_matlab_tfest(name, opts, margin):
    o = run_experiment("tf", [REAL / f"{name}_may19_1.csv"], options=opts)
    d = o.result.diagnostics
    published, num, den = TFEST[name]
    assert d["fit_percent"] >= published + margin, d["fit_percent"]
    # the same cost: tfest's published model, its initial state re-estimated, scores its fit
    from heli_id.kinds.tf import TFModel, simulate_on

    rec = o.records[0].window(opts["t_start"], opts.get("t_end"))
    u, y = rec.signal(opts["input"]), rec.signal(opts["output"])
    from heli_id.solvers.metrics import fit_percent
    from heli_id.kinds.tf import Setup

    s = Setup(u, y, 0.02, 2, len(num) - 1)
    m = TFModel(np.array(num), np.array(den), 0.0, s, np.zeros(0), None, y)
    assert fit_percent(y, simulate_on(m, u, y)[0]) == pytest.approx(published, abs=0.02)
    # and the poles are those of a lightly damped pair, stable
    poles = [complex(*p) for p in d["poles_continuous"]]
    assert all(p.real < 0 for p in poles) and abs(poles[0].imag) > 0
    # output error leaves residuals correlated over 9 % (yaw) to 25 % (pitch's step window)
    # of the record: the standard errors carry that caveat, said once
    said = [w for w in o.result.warnings if "residuals stay correlated over" in w]
    assert len(said) == 1 and said[0].startswith(f"{opts['output']}: "), o.result.warnings


@needs_real
@pytest.mark.parametrize("name, opts", [("pitch", PITCH), ("yaw", YAW)])
def test_default_arx_on_raw_logs(name, opts):
    """The default ARX (decimation, detrending and order chosen from the record): a positive,
    sensible simulation fit and mechanical poles near tfest's."""
    o = run_experiment("arx", [REAL / f"{name}_may19_1.csv"],
                       options={k: v for k, v in opts.items() if k not in ("poles", "zeros")})
    d = o.result.diagnostics
    assert d["fit_percent"] > 50, d["fit_percent"]
    ref = np.roots(TFEST[name][2])[0]
    poles = np.array([complex(*p) for p in d["poles_continuous"]])
    near = poles[np.argmin(np.abs(poles - ref))]
    assert abs(near - ref) / abs(ref) < 0.3, (near, ref)
    assert d["decimation"]["q"] > 1


def test_a_denominator_start_from_init_is_searched_too(runner, tmp_path):
    from heli_id.kinds.tf import fit_tf

    t, u, y = zoh_record(seed=4)
    T = float(t[1] - t[0])
    plain = fit_tf(u, y, T, 2, 1)
    started = fit_tf(u, y, T, 2, 1, start={1: 0.7, 2: 3.5})
    assert started.iterations["local_searches"] == plain.iterations["local_searches"] + 1
    for k, v in {"den_1": DEN[1], "den_2": DEN[2]}.items():
        got = started.fit[k]
        assert within(got, v, started.fit.se(k), k=4, rel=0.05), k
    with pytest.raises(ValueError, match="finite den_1"):
        fit_tf(u, y, T, 2, 1, start={1: float("nan")})
    p = _csv(tmp_path / "step.csv", t, u, y)
    base = ["fit", "tf", p, "--poles", "2", "--zeros", "1", "--no-report", "--json"]
    res = runner.invoke(cli, base + ["--init", "den_1=0.7", "--init", "den_2=3.5"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)["parameters"]["den_2"]
    assert within(got["value"], DEN[2], got["stderr"], k=4, rel=0.05)
    res = runner.invoke(cli, base + ["--init", "num_0=1"])
    assert res.exit_code == 1 and "it starts den_1, den_2; the numerator" in res.stderr
