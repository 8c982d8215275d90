"""ARX: least squares against a known equation-error system, order selection, residual tests
that pass on the right order and flag a too-low one, MISO, the virtual rig's mechanical poles
against the linearised model, and the excitation signals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.signal import lfilter

from heli_id import experiments
from heli_id.kinds.arx.estimator import fit_arx
from heli_id.cli import cli
from heli_id.simulation.excitation import mls, multisine, prbs
from heli_id.models import ce150
from heli_id.errors import InputError
from heli_id.workflows.runner import run_experiment

from conftest import make_record, within

A_TRUE = [1.0, -1.5, 0.7]
B_TRUE = [0.0, 0.5, 0.25]     # nk = 1, nb = 2


def _arx_data(n=4000, seed=0, noise=0.05):
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(n))
    e = noise * rng.standard_normal(n)
    y = lfilter(B_TRUE, A_TRUE, u) + lfilter([1.0], A_TRUE, e)
    return u, y


def test_arx_recovers_equation_error_system():
    u, y = _arx_data()
    m = fit_arx(y, u[:, None], "y", ["u"], 2, [2], [1], 0.1)
    truth = [-1.5, 0.7, 0.5, 0.25]
    for v, s, t in zip(m.theta, m.fit.stderr, truth):
        assert within(v, t, s, k=4, rel=0.02), (v, s, t)
    np.testing.assert_allclose(np.sort_complex(m.poles()), np.sort_complex(np.roots(A_TRUE)),
                               rtol=1e-2)


def test_order_selection_and_residual_tests():
    u, y = _arx_data(seed=1)
    t = np.arange(y.size) * 0.1
    rec = make_record({"t": t, "u1": u, "y_elev": y})
    # an equation-error system in discrete time: no decimation, AIC's choice
    r = experiments.get("arx").fit([rec], options={"na": "1:4", "nb": "1:3", "nk": "1:2",
                                                   "detrend": "none", "decimate": "1",
                                                   "select": "aic", "holdout": 0.3})
    o = r.diagnostics["outputs"]["y_elev"]
    assert (o["na"], o["nb"], o["nk"]) == (2, 2, 1)
    assert o["residuals_white"] and o["input_residual_p"] > 0.01
    assert r.diagnostics["fit_percent"] > 90
    low = experiments.get("arx").fit([rec], options={"na": "1", "nb": "1", "nk": "1",
                                                     "detrend": "none", "decimate": "1"})
    ol = low.diagnostics["outputs"]["y_elev"]
    assert not ol["residuals_white"]          # a too-low order is flagged
    assert any("far from white" in w for w in low.warnings)


def test_miso_two_inputs():
    rng = np.random.default_rng(2)
    n = 3000
    u1, u2 = np.sign(rng.standard_normal(n)), np.sign(rng.standard_normal(n))
    y = lfilter([0, 0.4], [1, -0.8], u1) + lfilter([0, 0, -0.3], [1, -0.8], u2) \
        + lfilter([1], [1, -0.8], 0.02 * rng.standard_normal(n))
    m = fit_arx(y, np.column_stack([u1, u2]), "y", ["u1", "u2"], 1, [1, 1], [1, 2], 0.1)
    np.testing.assert_allclose(m.theta, [-0.8, 0.4, -0.3], atol=0.02)


@pytest.mark.parametrize("args", [[], ["--decimate", "5", "--na", "2:10", "--nb", "1:6",
                                         "--nk", "1:2"]])
def test_virtual_rig_mechanical_poles_match_linearised_model(rig, runner, args):
    """The raw 100 Hz PRBS log with the defaults (decimation chosen by chapter 4's rule),
    and with a hand-picked decimation and wide order ranges."""
    f = rig["files"]
    res = runner.invoke(cli, ["fit", "arx", f["arx_prbs.csv"], "--validate",
                              f["arx_prbs_validation.csv"], "--input", "u1", "--output", "y_elev",
                              *args, "--params", f["truth.toml"], "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)["diagnostics"]
    assert d["fit_percent"] > 80 and d["fit_percent_kind"] == "simulation on the estimation record"
    (v,) = d["validation"]
    assert v["fit_percent"] > 80 and v["file"] == f["arx_prbs_validation.csv"] and v["x0"] == "data"
    if not args:
        assert d["decimation"]["q"] > 10 and "Bode" in d["decimation"]["rule"]
    lin = ce150.analyse(rig["truth"], elev=0.6, config=ce150.Config(fix_azim=True))
    mech = [complex(*p) for p in lin.summary["poles"] if abs(p[1]) > 0.1]
    arx = np.array([complex(*p) for p in d["poles_continuous"]])
    for p in mech:
        assert np.min(np.abs(arx - p)) / abs(p) < 0.05, (p, arx)
    assert max(d["pole_distance_relative"]) < 0.05


def test_prbs_is_a_maximum_length_sequence():
    s = mls(7)
    assert s.size == 127 and s.sum() == 64          # 2^(n-1) ones per period
    t, u = prbs(10.0, 0.01, 0.1, 0.2, 0.5, seed=3)
    assert set(np.round(np.unique(u), 12)) == {0.3, 0.7}
    assert np.all(np.diff(np.flatnonzero(np.diff(u) != 0)) % 10 == 0)


def test_multisine_band_and_amplitude():
    t, u = multisine(20.0, 0.01, 0.5, 2.0, 0.1, 0.4)
    assert np.max(np.abs(u - 0.4)) == pytest.approx(0.1)
    spec = np.abs(np.fft.rfft(u - u.mean()))
    f = np.fft.rfftfreq(u.size, 0.01)
    inband = (f >= 0.5) & (f <= 2.0)
    assert spec[inband].sum() > 0.999 * spec.sum()


def test_excite_command(runner, tmp_path):
    out = tmp_path / "u.csv"
    res = runner.invoke(cli, ["excite", "prbs", "--amplitude", "0.05", "--offset", "0.4",
                              "--duration", "30", "--clock", "0.2", "-o", str(out),
                              "--report", str(tmp_path / "u.pdf")])
    assert res.exit_code == 0, res.output
    from heli_id.io.load import load_records

    (r,) = load_records(out)
    assert r.n == 3000 and np.allclose(np.unique(r.signal("u1")), [0.35, 0.45])
    assert (tmp_path / "u.pdf").exists()


def _arx_csv(path, t, u, y):
    from heli_id.io.csv import write_csv

    write_csv(path, {"t": t, "u1": u, "y_elev": y})
    return str(path)


def test_a_constant_input_is_refused_and_points_a_step_to_fit_tf(tmp_path):
    u, y = _arx_data(n=600)
    t = np.arange(y.size) * 0.1
    with pytest.raises(InputError, match="column 'u1' is constant: it excites nothing.*fit tf "
                                         "--x0 zero"):
        run_experiment("arx", [_arx_csv(tmp_path / "c.csv", t, np.full(t.size, 0.4), y)],
                       options={"input": "u1", "output": "y_elev", "decimate": "1"})


def test_an_input_the_output_does_not_follow_is_said(tmp_path):
    """y driven by its own noise only: every b coefficient within its errors, and the run
    says the input's effect (even its sign) is not resolved."""
    rng = np.random.default_rng(3)
    n = 3000
    u = np.sign(rng.standard_normal(n))
    y = lfilter([1.0], A_TRUE, 0.1 * rng.standard_normal(n))
    o = run_experiment("arx", [_arx_csv(tmp_path / "n.csv", np.arange(n) * 0.1, u, y)],
                       options={"input": "u1", "output": "y_elev", "decimate": "1",
                                "na": "2", "nb": "2", "nk": "1"})
    assert any("every b coefficient of u1 lies within 2 standard errors of zero" in w
               for w in o.result.warnings), o.result.warnings
    u2, y2 = _arx_data(n=3000)
    ok = run_experiment("arx", [_arx_csv(tmp_path / "ok.csv", np.arange(3000) * 0.1, u2, y2)],
                        options={"input": "u1", "output": "y_elev", "decimate": "1",
                                 "na": "2", "nb": "2", "nk": "1"})
    assert not any("every b coefficient" in w for w in ok.result.warnings)
    g = ok.result.diagnostics["outputs"]["y_elev"]["static_gain"]["u1"]["value"]
    assert g == pytest.approx(sum(B_TRUE) / sum(A_TRUE), rel=0.05)


def _from_deflection(path, seed: int, y_past, n: int = 600, noise: float = 0.02):
    """The ARX truth (A_TRUE, B_TRUE) on a held random binary input, its past outputs
    ``y_past`` (y(−1), y(−2): a deflection, not rest) and past inputs 0; white output noise.
    Returns the file and the noise-free output."""
    from scipy.signal import lfiltic

    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-1.0, 1.0], n // 8 + 1), 8)[:n]
    clean, _ = lfilter(B_TRUE, A_TRUE, u, zi=lfiltic(B_TRUE, A_TRUE, y_past, [0.0, 0.0]))
    y = clean + noise * rng.standard_normal(n)
    return _arx_csv(path, np.arange(n) * 0.1, u, y), clean, y


def test_validation_initial_state_estimate_zero_data(runner, tmp_path):
    """--validate-x0 and validate --x0 on an ARX file, by one rule: a validation record that
    starts from a deflection (not rest) is followed as well as the noise-free truth follows
    it when the initial conditions are estimated (MATLAB compare's 'e'); from rest ('z') the
    deflection's decay is missed; data (the fit's own, the default) starts from the first
    samples; fit is refused in one line (an ARX fit estimates no initial state)."""
    from heli_id.solvers.metrics import fit_percent

    est, _, _ = _from_deflection(tmp_path / "est.csv", 1, [0.0, 0.0], n=3000)
    val, clean, y = _from_deflection(tmp_path / "val.csv", 2, [12.0, 9.0])
    best = fit_percent(y, clean)                  # the truth itself, from its true start
    out = tmp_path / "arx.toml"
    opts = ["--input", "u1", "--output", "y_elev", "--na", "2", "--nb", "2", "--nk", "1",
            "--detrend", "none", "--decimate", "1"]
    got = {}
    for mode in ("estimate", "zero", "data"):
        res = runner.invoke(cli, ["fit", "arx", est, *opts, "--validate", val,
                                  "--validate-x0", mode, "-o", str(out), "--json",
                                  "--no-report"])
        assert res.exit_code == 0, res.output
        (fitted,) = json.loads(res.stdout)["diagnostics"]["validation"]
        res = runner.invoke(cli, ["validate", str(out), val, "--x0", mode, "--json"])
        assert res.exit_code == 0, res.output
        (checked,) = json.loads(res.stdout)["diagnostics"]["validation"]
        assert fitted["x0"] == checked["x0"] == mode
        assert fitted["fit_percent"] == pytest.approx(checked["fit_percent"], rel=0, abs=1e-9)
        got[mode] = fitted["fit_percent"]
    assert abs(got["estimate"] - best) < 0.5, (got, best)
    assert got["zero"] < best - 5, (got, best)
    res = runner.invoke(cli, ["validate", str(out), val, "--json"])      # default: data
    assert json.loads(res.stdout)["diagnostics"]["validation"][0]["fit_percent"] == \
        pytest.approx(got["data"], rel=0, abs=1e-9)
    for cmd in (["validate", str(out), val, "--x0", "fit"],
                ["fit", "arx", est, *opts, "--validate", val, "--validate-x0", "fit",
                 "-o", str(tmp_path / "no.toml")]):
        res = runner.invoke(cli, cmd)
        assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1, res.output
        assert "fit: an ARX fit estimates no initial state to reuse" in res.stderr
    assert not (tmp_path / "no.toml").exists()


def test_simulate_starts_an_arx_file_as_its_stored_model_does(tmp_path):
    """heli-id simulate (api.simulate) and api.load(...).simulate start an ARX file alike,
    from the record's first samples (the file's own rule); simulate had started it from
    rest once 'zero' became one of its validation rules."""
    from pathlib import Path

    from heli_id import api
    from heli_id.io.load import load_records

    lab = Path(__file__).resolve().parent.parent / "datasets" / "ce150-a"
    arx = tmp_path / "arx.toml"
    api.fit("arx", lab / "arx_prbs.csv", input=["u1"], output=["y_elev"]).to_params(arx)
    val = lab / "arx_prbs_validation.csv"
    via_cli = api.simulate(arx, val).columns["y_elev"]
    own = api.load(arx).simulate(load_records(str(val))[0])["y_elev"]
    np.testing.assert_allclose(via_cli, own, rtol=1e-12, atol=0)
    assert abs(via_cli[0]) > 0                    # the record's first sample, not rest


def test_a_validation_record_whose_input_rests_is_scored(tmp_path):
    """Excitation is needed to estimate, not to score: the 2-DOF yaw log (v_pitch = 0) was
    refused as 'v_pitch is constant' by fit arx --validate and heli-id validate alike."""
    from pathlib import Path

    from heli_id import api

    lab = Path(__file__).resolve().parent.parent / "datasets" / "ce150-a"
    est = lab / "arx_prbs.csv"
    rest = tmp_path / "rest.csv"
    text = open(est).read().splitlines()
    head = [ln for ln in text if ln.startswith("#")] + ["t,u1,y_elev"]
    rows = [ln.split(",") for ln in text if ln and not ln.startswith("#") and ln[0].isdigit()]
    rest.write_text("\n".join(head + [f"{r[0]},0.3,{r[2]}" for r in rows[:3000]]) + "\n")
    arx = tmp_path / "arx.toml"
    fit = api.fit("arx", est, input=["u1"], output=["y_elev"], validate=[str(rest)])
    fit.to_params(arx)
    (own,) = fit.diagnostics["validation"]
    (rec,) = api.validate(arx, rest).records
    assert np.isfinite(rec.fit_percent) and rec.fit_percent == pytest.approx(
        own["fit_percent"], rel=1e-9)
