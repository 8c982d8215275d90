"""Hammerstein–Wiener models (``heli-id fit hw``, issue 35): the maps and the linear block's
exact derivatives, the simulation against scipy's ZOH, the fit on a virtual rig with a dead
band and stops (known truth), identifiability of a dead zone never entered, the CLI round trip
fit → validate → simulate, a bad parameter file refused, and the real 2-DOF lab's pitch log."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest
from click.testing import CliRunner

from heli_id.cli import cli
from heli_id.kinds.hw import estimator as E
from heli_id.kinds.hw import maps, virtual
from heli_id.kinds.hw.model import HWModel

REAL = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "real", "heli2dof-lab")


def _fd(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize("kind,order,p", [
    ("deadzone", 0, [-1.0, 1.5, 0.6]), ("saturation", 0, [-2.0, 3.0]),
    ("pwlinear", 4, [-4.0, -1.0, 0.5]), ("poly", 3, [0.3, 0.2, -0.1]), ("none", 0, [])])
def test_map_values_and_exact_derivatives(kind, order, p):
    x = np.linspace(-6, 6, 97) + 0.0123                # no sample on a kink
    spec = maps.spec_for(kind, order, np.linspace(-5, 5, 11))
    p = np.asarray(p, float)
    f, fx, J = maps.evaluate(spec, x, p)
    assert np.allclose(fx, _fd(lambda xx: maps.evaluate(spec, xx, p, False), x, 1e-6), atol=1e-7)
    for j in range(p.size):
        e = np.zeros(p.size)
        e[j] = 1e-6
        num = (maps.evaluate(spec, x, p + e, False) - maps.evaluate(spec, x, p - e, False)) / 2e-6
        assert np.allclose(J[:, j], num, atol=1e-6), (kind, j)
    if kind == "deadzone":                             # zero in the band, slopes 1 and 0.6
        assert np.all(f[(x > -1) & (x < 1.5)] == 0)
        assert np.isclose(maps.evaluate(spec, np.array([3.5]), p, False)[0], 2.0)
        assert np.isclose(maps.evaluate(spec, np.array([-3.0]), p, False)[0], -1.2)
    if kind == "saturation":
        assert f.min() == -2.0 and f.max() == 3.0


@pytest.mark.parametrize("time,x0", [("continuous", "zero"), ("continuous", "estimate"),
                                     ("discrete", "estimate")])
def test_linear_block_sensitivities_are_exact(time, x0):
    s = E.Structure(("v",), "y", (maps.MapSpec("deadzone"),), maps.MapSpec("saturation"), time,
                    2, 1, 0.02, x0=x0, offset=True, delay_free=time == "continuous")
    sl = s.slices(1)
    th = np.zeros(sl["size"])
    th[sl[("in", 0)]] = [-1.0, 1.5, 0.6]
    th[sl["den"]] = [0.8, 1.6] if time == "continuous" else [-1.95, 0.96]
    th[sl[("num", 0)]] = [0.04, 0.12] if time == "continuous" else [0.001, 0.0008]
    if s.delay_free:
        th[sl["delay"]] = 0.13                          # a fractional delay
    th[sl["out"]] = [-0.05, 0.45]
    th[sl["offset"]] = 0.01
    if x0 == "estimate":
        th[sl[("x0", 0)]] = [0.1, -0.05]
    _, v = virtual.voltage()
    d = E.Data(v[:, None], np.zeros(v.size))
    y, J = E.simulate(s, th, d, 0, 1, jac=True)
    for k in range(th.size):
        h = 1e-6 * max(abs(th[k]), 1e-2)
        e = np.zeros(th.size)
        e[k] = h
        up, dn = E.simulate(s, th + e, d, 0, 1), E.simulate(s, th - e, d, 0, 1)
        num = (up - dn) / (2 * h)
        scale = max(np.max(np.abs(num)), 1e-9)
        # a sample whose perturbations fall on two branches of a map (a kink) has no
        # two-sided derivative: compared where the one-sided differences agree
        smooth = np.abs((up - y) - (y - dn)) / h <= 1e-3 * scale
        assert smooth.mean() > 0.995
        assert np.max(np.abs(J[smooth, k] - num[smooth])) <= 1e-5 * scale, k


def test_simulation_is_the_exact_zoh_of_scipy():
    """The linear block with the maps at the identity against scipy's ZOH discretisation with
    the delay a whole number of samples (an independent implementation)."""
    from scipy.signal import cont2discrete, dlsim

    s = E.Structure(("v",), "y", (maps.MapSpec("none"),), maps.MapSpec("none"), "continuous",
                    2, 1, 0.02)
    th = np.array([0.8, 1.6, 0.04, 0.12])
    _, v = virtual.voltage()
    y = E.simulate(s, th, E.Data(v[:, None], np.zeros(v.size)), 0, 1, delay=0.1)
    num, den, _ = cont2discrete(([0.04, 0.12], [1, 0.8, 1.6]), 0.02, method="zoh")
    num = num.ravel()[1:]                   # its leading coefficient is 0 (strictly proper)
    ref = dlsim((num, den, 0.02), np.r_[np.zeros(5), v][:v.size])[1].ravel()
    assert np.allclose(y, ref, atol=1e-10 * np.abs(ref).max())


def _within(values, stderr, truth, k=3.0, rel=0.05):
    bad = [f"{n}: {values[n]:.6g} ± {stderr[n]:.3g}, truth {t:.6g}" for n, t in truth.items()
           if not (abs(values[n] - t) <= k * stderr[n] and abs(values[n] - t) <= rel * abs(t))]
    assert not bad, bad


def test_fit_recovers_the_dead_band_and_stops_of_a_known_truth():
    rec = virtual.record(seed=3)
    s = virtual.structure()
    f = E.fit_hw(s, [E.Data(rec["v"][:, None], rec["y"])], delay="estimate")
    vals = dict(zip(f.fit.names, f.fit.values))
    ses = dict(zip(f.fit.names, f.fit.stderr))
    _within(vals, ses, virtual.TRUTH)
    # the global optimum: no worse than the truth itself, and every local search agrees
    truth_cost = float(np.sum((rec["y"] - rec["y_true"]) ** 2))
    assert f.fit.ssr <= truth_cost
    assert max(f.search["local_costs"]) <= 1.001 * f.fit.ssr


def test_a_start_off_the_datas_range_is_searched_beside_the_datas_starts():
    """--init v_upper = 20 V (the truth's 1.5 V; the record's input within ±3 V) was forced on
    every start of the multi-start: the fit ended at 68.8 % with a dead band to 20 V. Now the
    data's starts run beside it and the truth comes back."""
    rec = virtual.record(seed=3)
    s = virtual.structure()
    f = E.fit_hw(s, [E.Data(rec["v"][:, None], rec["y"])], init={"v_upper": 20.0})
    vals = dict(zip(f.fit.names, f.fit.values))
    ses = dict(zip(f.fit.names, f.fit.stderr))
    _within(vals, ses, {k: v for k, v in virtual.TRUTH.items() if k != "delay"})


def test_a_dead_zone_never_entered_is_named_not_identifiable():
    """Voltages never below the dead zone's lower threshold: its lower threshold and slope
    are not identifiable, and the identifiability analysis says so (infinite errors)."""
    t, v = virtual.voltage()
    v = np.abs(v)                                       # never below −1 V
    truth = virtual.TRUTH
    s = virtual.structure()
    theta = np.array([truth[n] for n in s.names(1)])
    y = E.simulate(s, theta, E.Data(v[:, None], np.zeros(v.size)), 0, 1)
    y = y + np.random.default_rng(1).normal(0, 0.002, y.size)
    f = E.fit_hw(s, [E.Data(v[:, None], y)], delay=0.1)
    s2 = E.Structure(**{**s.__dict__, "delay_free": False})
    f = E.fit_hw(s2, [E.Data(v[:, None], y)], delay=0.1)
    se = dict(zip(f.fit.names, f.fit.stderr))
    assert np.isinf(se["v_lower"]) and np.isinf(se["v_slope_lower"])
    said = " ".join(f.fit.identifiability.warnings)
    assert "v_lower" in said and "v_slope_lower" in said
    assert abs(dict(zip(f.fit.names, f.fit.values))["v_upper"] - 1.5) < 3 * se["v_upper"]


def test_discrete_block_keeps_the_maps_truth():
    """--time discrete: the thresholds and stops do not depend on how the linear block is
    written (the ZOH of the truth's block is exactly a discrete 2-pole block)."""
    rec = virtual.record(seed=5)
    s = E.Structure(**{**virtual.structure().__dict__, "time": "discrete", "delay_free": False})
    f = E.fit_hw(s, [E.Data(rec["v"][:, None], rec["y"])], delay=0.1)
    vals = dict(zip(f.fit.names, f.fit.values))
    ses = dict(zip(f.fit.names, f.fit.stderr))
    _within(vals, ses, {k: virtual.TRUTH[k] for k in ("v_lower", "v_upper", "v_slope_lower",
                                                      "y_lower", "y_upper")})


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    d = tmp_path_factory.mktemp("hw")
    virtual.write_csv(str(d / "est.csv"), seed=11)
    virtual.write_csv(str(d / "val.csv"), seed=12)
    r = _run(["fit", "hw", str(d / "est.csv"), "--input", "v", "--output", "y", "--poles", "2",
              "--zeros", "1", "--delay", "estimate", "--input-nonlinearity", "deadzone",
              "--output-nonlinearity", "saturation", "--x0", "zero", "-o", str(d / "hw.toml"),
              "--no-report", "--json", "--validate", str(d / "val.csv")])
    assert r.exit_code == 0, r.output
    return d, json.loads(r.stdout)


def test_cli_fit_validate_simulate_round_trip(fitted):
    d, doc = fitted
    vals = {k: p["value"] for k, p in doc["parameters"].items()}
    ses = {k: p["stderr"] for k, p in doc["parameters"].items()}
    _within(vals, ses, virtual.TRUTH)
    assert doc["parameters"]["v_upper"]["unit"] == "V"
    assert doc["parameters"]["y_lower"]["unit"] == "rad"
    assert doc["diagnostics"]["fit_percent"] > 97
    (val,) = doc["diagnostics"]["validation"]
    assert val["x0"] == "zero" and val["fit_percent"] > 97
    r = _run(["validate", str(d / "hw.toml"), str(d / "val.csv"), "--json"])
    assert r.exit_code == 0, r.output
    (again,) = json.loads(r.stdout)["diagnostics"]["validation"]
    assert again["fit_percent"] == pytest.approx(val["fit_percent"], rel=1e-9)
    r = _run(["simulate", str(d / "hw.toml"), str(d / "val.csv"), "-o", str(d / "sim.csv")])
    assert r.exit_code == 0, r.output
    import pandas as pd

    sim = pd.read_csv(d / "sim.csv", comment="#")
    truth = virtual.record(seed=12)["y_true"]
    err = sim["y [rad]"].to_numpy() - truth
    assert np.sqrt(np.mean(err ** 2)) < 0.5 * 0.002        # below the noise: the truth's model
    m = HWModel.from_params(str(d / "hw.toml"))
    assert np.allclose(np.sort_complex(m.poles), np.sort_complex(np.roots([1, 0.8, 1.6])),
                       rtol=0.02)
    assert np.isclose(abs(m.freqresp([0.0])[0, 0]), 0.12 / 1.6, rtol=0.02)
    from heli_id import api

    v = api.validate(d / "hw.toml", d / "val.csv")
    assert v.diagnostics["validation"][0]["fit_percent"] == pytest.approx(val["fit_percent"])
    assert np.allclose(api.simulate(d / "hw.toml", d / "val.csv").columns["y"],
                       sim["y [rad]"].to_numpy(), atol=1e-8)
    again = HWModel.from_params(m.to_params())          # the typed model's own TOML content
    assert again.to_params()["provenance"][0]["kind"] == "hw"
    rec = {"t": sim["t [s]"].to_numpy(), "v": sim["v [V]"].to_numpy()}
    assert np.array_equal(again.simulate(rec)["y"], m.simulate(rec)["y"])
    assert np.allclose(m.simulate(rec)["y"], sim["y [rad]"].to_numpy(), atol=1e-8)


@pytest.mark.parametrize("edit,key", [
    (lambda t: t.replace("[matrices.x0]\nvalue = [", "[matrices.x0]\nvalue = [[1.0],"), "x0"),
    (lambda t: re.sub(r"value = [-+0-9.e]+\n", "value = nan\n", t, count=1), "value"),
    (lambda t: t.replace("[parameters.den_2]", "[parameters.den_9]"), "den_2"),
    (lambda t: t.replace('unit = "V"', 'unit = "mV"', 1), "unit"),
    (lambda t: t.replace("poles = 2", "poles = 0"), "poles"),
    # the structure's own entries: typed, bounded, their choices checked (no traceback, no
    # build of a 10⁸-term map)
    (lambda t: re.sub(r"order = 0\b", "order = 100000000", t, count=1), "order"),
    (lambda t: re.sub(r"\noffset = (true|false)\n", '\noffset = "no"\n', t), "offset"),
])
def test_a_bad_hw_parameter_file_is_refused_in_one_line(fitted, tmp_path, edit, key):
    d, _ = fitted
    bad = tmp_path / "bad.toml"
    bad.write_text(edit((d / "hw.toml").read_text()))
    out = tmp_path / "out.csv"
    for args in (["validate", str(bad), str(d / "val.csv")],
                 ["simulate", str(bad), str(d / "val.csv"), "-o", str(out)]):
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 1, r.output
        line = r.output.strip().splitlines()[-1]
        assert str(bad) in line and key in line, line
        assert not out.exists()


@pytest.mark.skipif(not os.path.isfile(os.path.join(REAL, "pitch_may19_1.csv")),
                    reason="the real logs are not here")
def test_the_2dof_labs_pitch_log_dead_band_and_stop():
    """The whole record from rest: ≥ 90 % in sample; the dead zone's upper threshold where the
    record's pitch leaves its stop on the slow ramp down (within 1 V), the stop at the
    record's minimum pitch (within 0.01 rad)."""
    from heli_id import api

    path = os.path.join(REAL, "pitch_may19_1.csv")
    f = api.fit_hw(path, input="v_pitch", output="pitch", poles=2, zeros=1,
                   input_nonlinearity="deadzone", output_nonlinearity="saturation", x0="zero")
    assert f.diagnostics["fit_percent"] >= 90
    import pandas as pd

    d = pd.read_csv(path, comment="#")
    t, p, v = d["t [s]"].to_numpy(), d["pitch"].to_numpy(), d["v_pitch [V]"].to_numpy()
    k = np.flatnonzero((t > 20) & (p <= p.min()))[0]     # the ramp's arrival at the stop
    assert abs(f.values["v_pitch_upper"] - v[k]) < 1.0
    assert abs(f.values["pitch_lower"] - p.min()) < 0.01
    assert np.isinf(f.stderr["pitch_upper"])            # the upper stop is never reached


def test_from_params_refuses_another_kinds_file(fitted, tmp_path):
    from heli_id.errors import InputError

    d, _ = fitted
    bad = tmp_path / "other.toml"
    bad.write_text((d / "hw.toml").read_text().replace('kind = "hw"', 'kind = "tf"')
                   .replace('experiment = "hw"', 'experiment = "tf"'))
    with pytest.raises(InputError, match=f"{bad}: not a fit hw parameter file"):
        HWModel.from_params(str(bad))


def test_records_fitted_jointly_each_with_its_own_initial_state():
    """Two records, each starting from its own (unknown) state of the linear block: the joint
    fit finds the truth and both initial states (--x0 estimate)."""
    s = E.Structure(**{**virtual.structure().__dict__, "x0": "estimate", "delay_free": False})
    truth = virtual.TRUTH
    x0s = ([0.05, -0.02], [-0.03, 0.04])
    data = []
    for k, x0 in enumerate(x0s):
        _, v = virtual.voltage(hold=1.5)
        v = v[::-1] if k else v
        th = np.r_[[truth[n] for n in s.names(1) if not n.startswith("x0_")], x0]
        y = E.simulate(s, th, E.Data(v[:, None], np.zeros(v.size)), 0, 1, delay=0.1)
        data.append(E.Data(v[:, None], y + np.random.default_rng(k).normal(0, 0.002, v.size)))
    f = E.fit_hw(s, data, delay=0.1)
    vals = dict(zip(f.fit.names, f.fit.values))
    ses = dict(zip(f.fit.names, f.fit.stderr))
    _within(vals, ses, {k: v for k, v in truth.items() if k != "delay"})
    _within(vals, ses, {f"x0_{r}_{j}": x0s[r][j] for r in range(2) for j in range(2)}, rel=0.2)


def test_datasets_generate_writes_the_virtual_rig_with_its_truth(tmp_path):
    r = _run(["datasets", "generate", "--rig", "hw", "--seed", "4", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    from heli_id.io.params import read_params

    truth = read_params(str(tmp_path / "truth.toml"))
    assert {k: p.value for k, p in truth.parameters.items()} == virtual.TRUTH
    assert truth.parameters["v_upper"].unit == "V" and truth.parameters["delay"].unit == "s"
    import pandas as pd

    est = pd.read_csv(tmp_path / "hw_estimation.csv", comment="#")
    assert np.allclose(est["y [rad]"], virtual.record(4)["y"], atol=1e-6)


def test_the_lab_report_lists_every_parameter_of_an_hw_file(fitted, monkeypatch):
    """heli-id report's page of an hw file holds all the fit's parameters (the offset too,
    which a structure guessed from no data would drop)."""
    import heli_id.report.document as document
    from heli_id.io.params import read_params
    from heli_id.workflows.lab_report import file_documents

    d, _ = fitted
    seen = {}
    real = document.facts_document

    def recorded(facts, *a, **k):
        seen.update(facts.parameters)
        return real(facts, *a, **k)
    monkeypatch.setattr(document, "facts_document", recorded)
    file_documents(str(d / "hw.toml"))
    assert set(seen) == set(read_params(d / "hw.toml").parameters)
