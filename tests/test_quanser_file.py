"""A Quanser 3-DOF parameter file as a stored model (heli_id.kinds.rig.quanser): the chain's
merged file loads, simulates and validates as the Quanser model; a wrong K_f validates worse;
api.validate is heli-id validate --json; the poles are model linearize's."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from heli_id import api
from heli_id.io.load import load_records
from heli_id.io.params import read_params

CHAIN = [("offset", "encoder-offset", ["rest.csv"]), ("hover", "hover", ["hover.csv"]),
         ("static", "elevation-static", [f"elev_{a}.csv" for a in (27, 32, 37, 42)]),
         ("dynamics", "elevation-dynamics", [f"elev_{a}.csv" for a in (27, 32, 37, 42)]),
         ("flight", "flight-dynamics", ["flight.csv"]),
         ("imu", "imu-noise", ["imu_still.csv", "imu_running.csv"]),
         ("kalman", "kalman-tune", ["flight.csv"])]


@pytest.fixture(scope="module")
def merged(quanser_rig, tmp_path_factory):
    """The experiment chain of experiments/quanser-a.toml run by heli-id batch on the virtual
    Quanser: its merged params.toml."""
    from click.testing import CliRunner

    from heli_id.cli import cli

    out = tmp_path_factory.mktemp("quanser-batch")
    runs = "".join(f'[[run]]\nname = "{n}"\nexperiment = "{e}"\ndata = ['
                   + ", ".join(f'"{os.path.join(quanser_rig["dir"], f)}"' for f in fs) + "]\n\n"
                   for n, e, fs in CHAIN)
    (out / "q.toml").write_text(f'[rig]\nid = "qtest"\nkind = "quanser"\n\n{runs}')
    res = CliRunner().invoke(cli, ["batch", str(out / "q.toml"), "--out", str(out / "b")])
    assert res.exit_code == 0, res.output
    return str(out / "b" / "qtest" / "params.toml")


def _with_kf(src: str, factor: float, dst) -> str:
    ps = read_params(src)
    p = ps.parameters["K_f"]
    ps.parameters["K_f"] = dataclasses.replace(p, value=p.value * factor)
    ps.write(str(dst))
    return str(dst)


def test_the_chains_file_loads_and_validates_as_the_quanser_model(quanser_rig, merged,
                                                                 tmp_path):
    from heli_id.kinds.rig.quanser import QuanserFile

    m = api.load(merged)
    assert isinstance(m, QuanserFile) and m.outputs == ("pitch", "elev", "travel")
    assert m.values["K_f"] == read_params(merged).parameters["K_f"].value
    # an open-loop record of the rig: both motors stepped at 1.4 s (the arm on the table before)
    rec = load_records(quanser_rig["files"]["elev_32.csv"])
    fits = {}
    for name, path in (("file", merged), ("truth", quanser_rig["truth_file"]),
                       ("wrong K_f", _with_kf(merged, 1.15, tmp_path / "wrong.toml"))):
        v = api.load(path).validate(rec, window=(1.4, None))
        (r,) = v.records
        assert v.diagnostics["fit_percent_kind"] == "simulation" and r.x0 == "estimate"
        fits[name] = r.fit_percent["elev"]
    assert fits["truth"] > 95 and fits["file"] > 80, fits
    assert fits["wrong K_f"] < fits["file"] - 20, fits


def test_a_three_axis_open_loop_record_recovers_the_truth(quanser_rig, merged, tmp_path):
    """An open-loop record of all three encoders made by the truth file's model (pitch
    doublets about hover, encoder noise): the truth validates near 100 %, the chain's file
    high, a K_f 15 % off clearly worse."""
    truth = api.load(quanser_rig["truth_file"])
    lin = truth.state_space()
    k1, k2, k3 = (quanser_rig["truth"][k] for k in ("K1", "K2", "K3"))
    t = np.arange(0, 12, 0.01)
    (a, w), (b, w2) = (0.2, 1.3), (0.3, 0.8)
    vs, vd = lin[5].sum() + b * np.cos(w2 * t), a * np.cos(w * t)
    path = tmp_path / "open.csv"
    # started where cosine voltages keep every axis about hover (e = 0: the elevation
    # encoder reads −e_offset there)
    p0, l0 = -k1 * a / w ** 2, k3 * k1 * a / w ** 4
    e0 = -truth.values["e_offset"] - k2 * b / w2 ** 2
    np.savetxt(path, np.column_stack([t, (vs + vd) / 2, (vs - vd) / 2, np.full(t.size, e0),
                                      np.full(t.size, p0), np.full(t.size, l0)]),
               delimiter=",", header="t,v_f,v_b,elev,pitch,travel", comments="")
    sim = truth.simulate(load_records(str(path))[0])
    assert sim["elev"][0] == pytest.approx(e0)
    rng = np.random.default_rng(3)
    cols = {"t": t, "v_f": (vs + vd) / 2, "v_b": (vs - vd) / 2,
            **{k: sim[k] + 1e-3 * rng.standard_normal(t.size) for k in ("elev", "pitch",
                                                                         "travel")}}
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",",
               header=",".join(cols), comments="")
    fit = {}
    for name, p in (("truth", quanser_rig["truth_file"]), ("file", merged),
                    ("wrong", _with_kf(merged, 1.15, tmp_path / "wrong.toml"))):
        v = api.validate(p, str(path))
        fit[name] = v.records[0].fit_percent
        drifts = any("the open-loop simulation of a closed-loop log" in w for w in v.warnings)
        assert drifts == (name == "wrong"), (name, v.warnings)
    for k in ("elev", "pitch", "travel"):
        assert fit["truth"][k] > 95 and fit["file"][k] > 85, fit
        assert fit["wrong"][k] < fit["file"][k] - 10, fit


def test_api_validate_is_the_command_and_simulate_writes(quanser_rig, merged, runner,
                                                         tmp_path):
    from heli_id.cli import cli

    log = quanser_rig["files"]["elev_37.csv"]
    res = runner.invoke(cli, ["validate", merged, log, "--t-start", "1.4", "--json",
                              "--no-report"])
    assert res.exit_code == 0, res.output + res.stderr
    cli_recs = json.loads(res.stdout)["diagnostics"]["validation"]
    assert cli_recs == [r.to_json() for r in api.validate(merged, log, t_start=1.4).records]
    out = tmp_path / "sim.csv"
    res = runner.invoke(cli, ["simulate", merged, quanser_rig["files"]["hover.csv"], "-o",
                              str(out)])
    assert res.exit_code == 0, res.output + res.stderr
    rec = load_records(str(out))[0]
    assert rec.signal("elev")[0] == pytest.approx(load_records(
        quanser_rig["files"]["hover.csv"])[0].signal("elev")[0])


def test_poles_are_model_linearizes(merged, runner):
    from heli_id.cli import cli

    res = runner.invoke(cli, ["model", "linearize", merged, "--json"])
    assert res.exit_code == 0, res.output + res.stderr
    want = np.sort_complex([complex(*p) for p in json.loads(res.stdout)["poles"]])
    got = np.sort_complex(api.load(merged).poles)
    assert got.shape == (6,) and np.allclose(got, want, rtol=1e-9, atol=1e-12)
    # the elevation's poles: damped (B_e from elevation-dynamics), not at the origin
    assert min(p.real for p in got) < -1e-3


def test_a_closed_loop_log_says_it_drifts(quanser_rig, merged):
    v = api.validate(merged, quanser_rig["files"]["flight.csv"])
    assert set(v.records[0].fit_percent) == {"pitch", "elev", "travel"}
    assert sum("the open-loop simulation of a closed-loop log" in w for w in v.warnings) == 1


def test_the_ce150s_options_are_refused_for_a_quanser_file(runner, tmp_path):
    """--noise, --seed, --setup, --from-equilibrium were taken and ignored (exit 0, no noise)
    for a Quanser file; --typical was refused as 'not a CE150 one'."""
    from pathlib import Path

    from heli_id.cli import cli

    data = Path(__file__).resolve().parent.parent / "datasets" / "quanser-a"
    truth, flight = data / "truth.toml", data / "flight.csv"
    for extra in (["--noise"], ["--seed", "3"], ["--setup", "azimuth-fixed"],
                  ["--from-equilibrium"], ["--typical"],
                  ["--setup", "standard"], ["--seed", "0"]):     # typed at their defaults too
        out = tmp_path / "q.csv"
        res = runner.invoke(cli, ["simulate", str(truth), str(flight), "-o", str(out), *extra])
        assert res.exit_code == 1 and not out.exists(), (extra, res.output)
        assert f"{extra[0]} is for rig files (the CE150's model), not the Quanser" in res.stderr


def test_model_linearize_refuses_the_ce150s_options_for_a_quanser_file(runner):
    """--setup (any value, the default too) and --typical were taken and ignored: the Quanser
    linearisation is at hover with the file's values."""
    from pathlib import Path

    from heli_id.cli import cli

    truth = str(Path(__file__).resolve().parent.parent / "datasets" / "quanser-a" / "truth.toml")
    for extra in (["--setup", "elevation-fixed"], ["--setup", "standard"], ["--typical"]):
        res = runner.invoke(cli, ["model", "linearize", truth, *extra])
        assert res.exit_code == 2 and "Traceback" not in res.output, (extra, res.output)
        assert f"{extra[0]}: the CE150 model's; the Quanser helicopter is linearised at " \
               "hover" in res.output, res.output
    assert runner.invoke(cli, ["model", "linearize", truth]).exit_code == 0
    for kw in ({"setup": "standard"}, {"typical": False}):
        with pytest.raises(TypeError, match="linearised at hover with the file's values"):
            api.linearize(truth, **kw)
    assert api.linearize(truth).poles.shape == (6,)


def test_model_quanser_on_the_chains_file_is_the_file_itself(quanser_rig, merged, runner,
                                                             tmp_path):
    """--model quanser asked the rig's file for the grey-box model's own ratios (K_g, K_l,
    d_p, …) by name and refused: the file is a model of the Quanser already, with its values."""
    from heli_id.cli import cli
    from heli_id.kinds.rig.quanser import QuanserFile

    assert isinstance(api.load(merged, model="quanser"), QuanserFile)
    log = quanser_rig["files"]["elev_37.csv"]
    plain = api.validate(merged, log, t_start=1.4)
    named = api.validate(merged, log, t_start=1.4, model="quanser")
    assert [r.to_json() for r in named.records] == [r.to_json() for r in plain.records]
    assert named.records[0].fit_percent["elev"] > 75            # the model, not a refusal
    res = runner.invoke(cli, ["validate", merged, log, "--t-start", "1.4", "--model", "quanser",
                              "--no-report"])
    assert res.exit_code == 0, res.output + res.stderr
    assert "note: --model quanser: the file's own model (the Quanser 3-DOF model)" in res.output
    hover = quanser_rig["files"]["hover.csv"]
    sims = {}
    for extra in ([], ["--model", "quanser"]):
        out = tmp_path / f"sim{len(extra)}.csv"
        res = runner.invoke(cli, ["simulate", merged, hover, "-o", str(out), *extra])
        assert res.exit_code == 0, res.output + res.stderr
        sims[len(extra)] = load_records(str(out))[0]
    for k in ("pitch", "elev", "travel"):
        assert np.array_equal(sims[0].signal(k), sims[2].signal(k))
    # another bundled model of the rig keeps asking for its own parameters
    with pytest.raises(Exception, match="lacks the parameters"):
        api.validate(merged, log, model="quanser-laas")
