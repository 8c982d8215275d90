"""fit ss (subspace start, output error, canonical form) and fit frf (periodic, spa), against
known truths: a published subspace example, noise-free data, the virtual CE150."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from heli_id.cli import cli
from heli_id.kinds.frf import estimator as frf
from heli_id.kinds.ss import subspace as sub
from heli_id.kinds.ss import zoh
from heli_id.io.csv import write_csv
from heli_id.models import ce150
from heli_id.virtual import ce150 as vce

# Van Overschee & De Moor, "N4SID: subspace algorithms for the identification of combined
# deterministic-stochastic systems", Automatica 30(1), 1994, §6 (the 4-state, 2×2 example;
# also the first example of their book, 1996)
A_VODM = np.array([[0.603, 0.603, 0, 0], [-0.603, 0.603, 0, 0],
                   [0, 0, -0.603, -0.603], [0, 0, 0.603, -0.603]])
B_VODM = np.array([[1.1650, -0.6965], [0.6268, 1.6961], [0.0751, 0.0591], [0.3516, 1.7971]])
C_VODM = np.array([[0.2641, -1.4462, 1.2460, 0.5774], [0.8717, -0.7012, -0.6390, -0.3600]])
D_VODM = np.array([[-0.1356, -1.2704], [-1.3493, 0.9846]])


def _markov(sys, k=8):
    A, B, C, D = sys
    return np.concatenate([D.ravel()] + [(C @ np.linalg.matrix_power(A, i) @ B).ravel()
                                         for i in range(k)])


def test_subspace_recovers_the_published_example_noise_free():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((800, 2))
    truth = sub.Discrete(A_VODM, B_VODM, C_VODM, D_VODM)
    y = sub.simulate(truth, u, np.array([0.5, -1.0, 0.2, 0.3]))
    m = sub.subspace([(u, y)], 4)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(m.sys.A)),
                       np.sort_complex(np.linalg.eigvals(A_VODM)), atol=1e-8)
    assert np.allclose(_markov(m.sys), _markov(truth), atol=1e-8)     # invariant of the basis
    assert m.singular_values[4] < 1e-10 * m.singular_values[3]        # order 4 is seen
    assert np.all(m.fit_percent > 100 - 1e-6)


def test_block_simulation_matches_the_recursion():
    rng = np.random.default_rng(1)
    u = rng.standard_normal((203, 2))
    sys = sub.Discrete(A_VODM, B_VODM, C_VODM, D_VODM)
    x = np.array([1.0, 2.0, -1.0, 0.5])
    ys = []
    for k in range(u.shape[0]):
        ys.append(C_VODM @ x + D_VODM @ u[k])
        x = A_VODM @ x + B_VODM @ u[k]
    assert np.allclose(sub.simulate(sys, u, np.array([1.0, 2.0, -1.0, 0.5])), ys, atol=1e-12)


def test_output_error_on_the_published_example_with_noise():
    """Noise on the outputs: the refined poles hold the truth within 3 standard errors and
    1 %; the static gains within 3 standard errors."""
    from heli_id.kinds.ss.fit import fit_ss

    rng = np.random.default_rng(11)
    u = rng.standard_normal((1500, 2))
    truth = sub.Discrete(A_VODM, B_VODM, C_VODM, D_VODM)
    y = sub.simulate(truth, u, np.array([1.0, -0.5, 0.3, 0.0])) + 0.1 * rng.standard_normal(
        (1500, 2))
    f = fit_ss([(u, y)], [4], names_in=["u1", "u2"], names_out=["y1", "y2"],
               units=(["1", "1"], ["1", "1"]), Ts=1.0, continuous=False, pem=False, x0=True,
               offset=False, direct=True, structure="coupled")
    true = np.linalg.eigvals(A_VODM)
    for p in f.poles_discrete:
        z = complex(p["re"], p["im"])
        t = true[np.argmin(np.abs(true - z))]
        assert abs(z.real - t.real) < 3 * p["re_se"] + 1e-12
        assert abs(z.imag - t.imag) < 3 * p["im_se"] + 1e-12
        assert abs(z - t) < 0.01 * abs(t)
    g_true = D_VODM + C_VODM @ np.linalg.solve(np.eye(4) - A_VODM, B_VODM)
    assert np.all(np.abs(f.gain - g_true) < 3 * f.gain_se)
    assert np.all(f.gain_se < 0.05 * np.abs(g_true))


# ------------------------------------------------------------------ virtual CE150
CFG = ce150.Config(n1=0, n2=0)     # motor lags folded into the torque: a 5-state plant


def _mimo_files(tmp_path, amplitude):
    truth = vce.draw_truth(2)
    files = []
    for name, seed, duration in (("est", 1, 120.0), ("val", 7, 60.0)):
        cols, eq = vce.mimo_prbs(truth, np.random.default_rng(seed + 50), seed=seed,
                                 duration=duration, config=CFG, amplitude=amplitude)
        path = tmp_path / f"mimo_{name}.csv"
        write_csv(path, cols, {"rig": "ce150-virtual"})
        files.append(str(path))
    return truth, eq, files


def _fit_ss(files, *extra):
    res = CliRunner().invoke(cli, ["fit", "ss", files[0], "--input", "u1", "--input", "u2",
                                   "--output", "y_elev", "--output", "y_azim", "--order", "4:6",
                                   "--validate", files[1], "--json", *extra])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)["diagnostics"]


def test_fit_ss_recovers_the_mechanical_poles_small_signal(tmp_path):
    """Around a setpoint with a small-signal PRBS (u1 ± 0.001 MU, u2 ± 0.01 MU, where the
    rig's nonlinearity moves the elevation pair by less than its standard error): the
    elevation pair and the azimuth integrator come back within 3 standard errors and 0.5 %."""
    truth, eq, files = _mimo_files(tmp_path, (0.001, 0.01))
    A, *_ = vce.linear_truth(truth, eq, CFG)
    true = np.linalg.eigvals(A)
    d = _fit_ss(files)
    assert d["refinement"] == "converged"
    poles = [complex(*p) for p in d["poles_continuous"]]
    se = [complex(*s) for s in d["poles_stderr"]]
    pair = max(true, key=lambda p: p.imag)
    k = int(np.argmin([abs(p - pair) for p in poles]))
    assert abs(poles[k].real - pair.real) < 3 * se[k].real
    assert abs(poles[k].imag - pair.imag) < 3 * se[k].imag
    assert abs(poles[k] - pair) < 0.005 * abs(pair)
    k0 = int(np.argmin(np.abs(poles)))                    # the azimuth's integrator
    assert abs(poles[k0]) < 3 * abs(se[k0]) + 1e-3


def test_fit_ss_validates_on_a_second_record(tmp_path):
    """A PRBS of the size a lab drives (u1 ± 0.01, u2 ± 0.03 MU): the 4:6 model simulates
    a second record of the rig at ≥ 95 % on both outputs (initial state estimated). The
    parameter file it writes validates the same through its stored model (as ``heli-id
    validate`` calls it), and from its stored x0 reproduces the estimation fit."""
    from heli_id import api
    from heli_id.io.params import read_params
    from heli_id.io.load import load_records

    _, _, files = _mimo_files(tmp_path, (0.01, 0.03))
    out = tmp_path / "ss.toml"
    d = _fit_ss(files, "-o", str(out))
    val = d["validation"][0]
    assert val["file"].endswith("mimo_val.csv")
    assert val["fit_percent"]["y_elev"] >= 95 and val["fit_percent"]["y_azim"] >= 95
    assert 4 <= d["order"] <= 6 and d["refinement"] == "converged"
    assert d["structure"] == "coupled" and d["shared_modes"]     # elevation sees azimuth modes
    params = read_params(out)
    stored = api.load(out)
    assert stored.kind == "ss"
    again = stored.validate(load_records(files[1]), x0="estimate").records[0]
    for y in ("y_elev", "y_azim"):
        assert again.fit_percent[y] == pytest.approx(val["fit_percent"][y], abs=1e-6)
    own = stored.validate(load_records(files[0]), x0="fit").records[0]
    for y in ("y_elev", "y_azim"):
        assert own.fit_percent[y] == pytest.approx(d["fit_percent"][y], abs=1e-4)
    A = np.array(params.matrices["A"]["value"])
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A)),
                       np.sort_complex([complex(*p) for p in d["poles_continuous"]]))


def test_fit_frf_periodic_contains_the_linearisation(tmp_path):
    """An odd multisine, six periods, azimuth fixed: the linearised rig's response (ZOH at
    the log's Ts) lies within 3 stderr of the estimate at ≥ 90 % of the excited lines."""
    truth = vce.draw_truth(3)
    cols, eq = vce.multisine_log(truth, np.random.default_rng(1))
    path = tmp_path / "ms.csv"
    write_csv(path, cols, {"period": 20.0})
    res = CliRunner().invoke(cli, ["fit", "frf", str(path), "--input", "u1", "--output",
                                   "y_elev", "--json", "-o", str(tmp_path / "frf.csv")])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["diagnostics"]["method"] == "periodic"
    f = doc["frf"]
    G = np.array(f["re"]) + 1j * np.array(f["im"])
    A, B, C, D = vce.linear_truth(truth, eq, ce150.AZIMUTH_FIXED)
    Ad, Bd = zoh(A, B, 0.01)
    G0 = frf.response(Ad, Bd, C, D, np.array(f["freq_hz"]), 0.01)[:, 0, 0]
    inside = np.abs(G - G0) <= 3 * np.array(f["stderr"])
    assert inside.mean() >= 0.9
    head = (tmp_path / "frf.csv").read_text().splitlines()
    assert "# input: u1" in head and "# output: y_elev" in head
    assert head[[not h.startswith("#") for h in head].index(True)] == \
        "freq [Hz],re,im,magnitude [dB],phase [deg],stderr,coherence"


def test_periodic_frf_noise_free_is_exact():
    """A linear discrete system driven by a multisine: the periodic estimate equals
    G(e^{jωTs}) to 1e-6 (relative), and its standard errors vanish."""
    from heli_id.simulation.excitation import multisine

    Ts = 0.01
    A = np.array([[0.94, 0.05], [-0.05, 0.94]])        # settles within the dropped period
    B = np.array([[0.0], [0.01]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    t, u = multisine(40.0, Ts, 0.05, 5.0, 1.0, 0.0, 10.0)
    y = sub.simulate(sub.Discrete(A, B, C, D), u[:, None])[:, 0]
    est = frf.periodic(u, y, Ts, 1000)
    G0 = frf.response(A, B, C, D, est.freq_hz, Ts)[:, 0, 0]
    assert np.max(np.abs(est.G - G0) / np.abs(G0)) < 1e-6
    assert np.max(est.stderr / np.abs(G0)) < 1e-6


def test_spa_noise_free_first_order_is_close():
    """spa on a white-noise-driven first-order system without noise: within its bias-free
    region (well below the resolution of a corner) the estimate holds the truth to 2 %."""
    rng = np.random.default_rng(4)
    u = rng.standard_normal(20000)
    A, B, C, D = np.array([[0.95]]), np.array([[0.05]]), np.array([[1.0]]), np.zeros((1, 1))
    y = sub.simulate(sub.Discrete(A, B, C, D), u[:, None])[:, 0]
    est = frf.spa(u, y, 1.0, lags=400)
    G0 = frf.response(A, B, C, D, est.freq_hz, 1.0)[:, 0, 0]
    band = est.freq_hz < 0.2
    assert np.median(np.abs(est.G[band] - G0[band]) / np.abs(G0[band])) < 0.02
    assert np.all(est.coherence[band] > 0.95)


def test_fit_frf_on_the_arx_prbs_log_matches_model_linearize(rig, tmp_path):
    """The virtual rig's azimuth-fixed PRBS log: spa holds `model linearize --setup
    azimuth-fixed` at the log's u1 within 3 stderr at ≥ 90 % of the frequencies up to 2 Hz
    (away from the resonance, whose flattening the report warns about)."""
    r = CliRunner()
    log = rig["files"]["arx_prbs.csv"]
    res = r.invoke(cli, ["fit", "frf", log, "--input", "u1", "--output", "y_elev", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["diagnostics"]["method"] == "spa"
    from heli_id.io.load import load_records

    u1 = float(np.mean(load_records(log)[0].signal("u1")))
    lin = r.invoke(cli, ["model", "linearize", rig["files"]["truth.toml"], "--setup",
                         "azimuth-fixed", "--u1", f"{u1:.9f}", "--json"])
    assert lin.exit_code == 0, lin.output
    L = json.loads(lin.stdout)
    A, B, C, D = (np.array(L[k], float) for k in "ABCD")
    f = np.array(doc["frf"]["freq_hz"])
    G = np.array(doc["frf"]["re"]) + 1j * np.array(doc["frf"]["im"])
    se = np.array(doc["frf"]["stderr"])
    Ad, Bd = zoh(A, B[:, :1], 0.01)
    G0 = frf.response(Ad, Bd, C[:1], D[:1, :1], f, 0.01)[:, 0, 0]
    band = (f > 0.05) & (f < 2.0)
    assert (np.abs(G - G0) <= 3 * se)[band].mean() >= 0.9


def test_fit_frf_refuses_a_parameter_file_name(tmp_path):
    truth = vce.draw_truth(3)
    cols, _ = vce.multisine_log(truth, np.random.default_rng(1), periods=3)
    path = tmp_path / "ms.csv"
    write_csv(path, cols, {"period": 20.0})
    res = CliRunner().invoke(cli, ["fit", "frf", str(path), "--input", "u1", "--output",
                                   "y_elev", "-o", str(tmp_path / "x.toml")])
    assert res.exit_code == 1 and ".csv" in res.output
    assert not (tmp_path / "x.toml").exists()


def test_prediction_error_with_an_innovations_gain():
    """Innovations form x(k+1) = A x + B u + K e, y = C x + D u + e (coloured output noise):
    prediction error recovers the poles within 3 standard errors and 2 %, and its one-step
    predictions leave the innovations (their spread within 10 % of the truth's)."""
    from heli_id.kinds.ss.fit import fit_ss

    rng = np.random.default_rng(5)
    N = 1500
    u = rng.standard_normal((N, 2))
    e = 0.3 * rng.standard_normal((N, 2))
    K = 0.5 * A_VODM @ np.linalg.pinv(C_VODM)          # A − KC stable: a valid predictor
    pred = sub.Discrete(A_VODM, np.hstack([B_VODM, K]), C_VODM, np.hstack([D_VODM, np.eye(2)]))
    y = sub.simulate(pred, np.hstack([u, e]))
    f = fit_ss([(u, y)], [4], names_in=["u1", "u2"], names_out=["y1", "y2"],
               units=(["1", "1"], ["1", "1"]), Ts=1.0, continuous=False, pem=True, x0=True,
               offset=False, direct=True, structure="coupled")
    true = np.linalg.eigvals(A_VODM)
    for p in f.poles_discrete:
        z = complex(p["re"], p["im"])
        t = true[np.argmin(np.abs(true - z))]
        assert abs(z.real - t.real) < 3 * p["re_se"] and abs(z.imag - t.imag) < 3 * p["im_se"]
        assert abs(z - t) < 0.02 * abs(t)
    resid = y - f.yhat[0]
    assert np.allclose(resid.std(axis=0), 0.3, rtol=0.1)        # the innovations are left
