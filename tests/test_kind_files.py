"""Model kinds' parameter files read and simulated as honestly as they are written: an
absurd or overflowing model refused in one line (never NaN rows or a traceback), an unstable
one that stays finite simulated but validated with a warning, matrices that repeat
parameters checked against them, the tf matrices' units pointing to their parameters', the
CE150 model's options refused for a model kind's file, every simulation's columns keyed by
name with the unit in every CSV header, infinite standard errors TOML floats everywhere."""

from __future__ import annotations

import math
import os
import re
import tomllib

import numpy as np
import pytest

from heli_id import api
from heli_id.cli import cli
from heli_id.errors import InputError

from conftest import ROOT

TRUTH = ROOT / "datasets" / "ce150-a" / "truth.toml"


def _record(path, seed: int, n: int = 1500, T: float = 0.02) -> str:
    """u1 a held random binary signal, y_elev = 4/(s² + 0.8·s + 4)·u1 (ZOH) and small noise."""
    from scipy.signal import cont2discrete, dlsim, tf2ss

    from heli_id.io.csv import write_csv

    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-0.1, 0.1], n // 25 + 1), 25)[:n]
    Ad, Bd, Cd, Dd, _ = cont2discrete(tf2ss([4.0], [1, 0.8, 4.0]), T, method="zoh")
    y = dlsim((Ad, Bd, Cd, Dd, T), u)[1].ravel() + 0.002 * rng.standard_normal(n)
    write_csv(path, {"t [s]": np.arange(n) * T, "u1": u, "y_elev": y})
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from click.testing import CliRunner

    d = tmp_path_factory.mktemp("kindfiles")
    out = {"est": _record(d / "est.csv", 1), "val": _record(d / "val.csv", 2), "dir": d}
    io = ["--input", "u1", "--output", "y_elev"]
    for kind, extra in (("tf", ["--poles", "2"]), ("ss", ["--order", "2"]), ("arx", []),
                        ("hw", ["--poles", "2", "--zeros", "0"])):
        out[kind] = str(d / f"{kind}.toml")
        res = CliRunner().invoke(cli, ["fit", kind, out["est"], *io, *extra, "-o", out[kind],
                                       "--no-report"])
        assert res.exit_code == 0, res.output
    return out


def _edit(src: str, dst, old: str, new: str) -> str:
    text = open(src).read()
    assert old in text, old
    with open(dst, "w") as fh:
        fh.write(text.replace(old, new, 1))
    return str(dst)


def _one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 1 and len(lines) == 1 and lines[0].startswith("heli-id: error: "), \
        (res.exit_code, res.stderr)
    return lines[0]


def _value_block(text: str, table: str) -> tuple[int, int]:
    """Where ``[TABLE]``'s ``value = [...]`` array sits in a TOML text."""
    i = text.index(f"[{table}]")
    a = text.index("value = [", i)
    return a, text.index("\n]", a) + 2


def _set_matrix(src: str, dst, table: str, value) -> str:
    text = open(src).read()
    a, b = _value_block(text, table)
    with open(dst, "w") as fh:
        fh.write(text[:a] + f"value = {value!r}\n" + text[b:])
    return str(dst)


def _set_parameter(src: str, dst, name: str, value: str) -> str:
    text = open(src).read()
    new, n = re.subn(rf"(\[parameters\.{name}\]\nvalue = )[^\n]+", rf"\g<1>{value}", text)
    assert n == 1
    with open(dst, "w") as fh:
        fh.write(new)
    return str(dst)


# ------------------------------------------------------------------ 1. absurd models
def test_an_unknown_state_space_time_is_refused_naming_the_file_and_matrix(files, runner,
                                                                           tmp_path):
    bad = _edit(files["ss"], tmp_path / "ss.toml", 'time = "continuous"', 'time = "banana"')
    with pytest.raises(InputError, match=r"ss\.toml: \[matrices\.A\] time = 'banana'.*"
                                         "continuous or discrete"):
        api.load(bad)
    line = _one_error_line(runner.invoke(cli, ["validate", bad, files["val"]]))
    assert "[matrices.A]" in line and "banana" in line
    res = runner.invoke(cli, ["simulate", bad, files["val"], "-o", str(tmp_path / "s.csv")])
    _one_error_line(res)
    assert not (tmp_path / "s.csv").exists()


@pytest.mark.parametrize("kind, table, value, names", [
    ("ss", "matrices.A", [[1e140, 1.0], [-4.0, -0.8]], []),     # A11: fixed by the form
    ("arx", "matrices.arx_A_y_elev", [1.0, 1e149], ["arx_y_elev_a1"]),
    ("tf", "matrices.den", [1.0, -1e149, 4.0], ["den_1", "den_2"]),
    ("hw", "matrices.den", [1.0, -1e140, 4.0], ["den_1", "den_2"])])
def test_a_simulation_that_overflows_is_refused_and_nothing_written(files, runner, tmp_path,
                                                                     kind, table, value, names):
    bad = _set_matrix(files[kind], tmp_path / f"{kind}.toml", table, value)
    for k, name in enumerate(names, 1):     # the parameters the matrix repeats, edited alike
        bad = _set_parameter(bad, bad, name, repr(value[k]))
    for cmd in (["validate", bad, files["val"]],
                ["simulate", bad, files["val"], "-o", str(tmp_path / "s.csv")]):
        line = _one_error_line(runner.invoke(cli, cmd))
        assert f"{kind}.toml" in line and "overflows on" in line and "val.csv at t = " in line \
            and "unstable or absurd" in line, line
    assert not (tmp_path / "s.csv").exists()
    with pytest.raises(InputError, match="overflows"):
        api.validate(bad, files["val"])


def test_an_unstable_model_that_stays_finite_is_simulated_and_validate_warns(files, runner,
                                                                             tmp_path):
    """A(q) = 1 − 1.1 q⁻¹ (a pole at z = 1.1; at 1.05 the free mode over the 75 samples could
    stay small by chance): its simulation grows but stays finite; simulate writes it,
    validate says it is unstable (exit 0: a user may want to see it)."""
    f = _set_matrix(files["arx"], tmp_path / "arx.toml", "matrices.arx_A_y_elev", [1.0, -1.1])
    f = _set_parameter(f, f, "arx_y_elev_a1", "-1.1")
    res = runner.invoke(cli, ["validate", f, files["val"]])
    assert res.exit_code == 0, res.output
    assert "the model is unstable" in res.stderr and "|z| = 1.1" in res.stderr
    res = runner.invoke(cli, ["simulate", f, files["val"], "-o", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    from heli_id.io.load import load_records

    y = load_records(str(tmp_path / "s.csv"))[0].signal("y_elev")
    y = y - api.load(f).operating_point["y_elev"]          # about the fit's operating point
    assert np.all(np.isfinite(y)) and abs(y[-1]) > 10 * abs(y[10])       # it grows
    # a continuous one alike: the tf's right-half-plane pair
    f = _set_matrix(files["tf"], tmp_path / "tf.toml", "matrices.den", [1.0, -0.1, 4.0])
    f = _set_parameter(_set_parameter(f, f, "den_1", "-0.1"), f, "den_2", "4.0")
    res = runner.invoke(cli, ["validate", f, files["val"]])
    assert res.exit_code == 0 and "unstable (a pole at 0.05" in res.stderr, res.stderr
    assert "unstable" not in runner.invoke(cli, ["validate", files["tf"], files["val"]]).stderr


# ------------------------------------------------------------------ 2. repeated parameters
@pytest.mark.parametrize("kind, name, matrix", [
    ("tf", "den_1", "den"), ("tf", "num_0", "num"), ("arx", "arx_y_elev_a2", "arx_A_y_elev"),
    ("arx", "arx_y_elev_b1_u1", "arx_B_y_elev_u1"), ("ss", "a0_x1", "A"), ("ss", "B_x2_u1", "B"),
    ("hw", "den_2", "den"), ("hw", "num_u1_0", "num")])
def test_parameters_and_the_matrices_repeating_them_must_agree(files, runner, tmp_path, kind,
                                                               name, matrix):
    bad = _set_parameter(files[kind], tmp_path / f"{kind}.toml", name, "99")
    for cmd in (["validate", bad, files["val"]], ["report", bad, "-o", str(tmp_path / "r.pdf")],
                ["simulate", bad, files["val"], "-o", str(tmp_path / "s.csv")]):
        line = _one_error_line(runner.invoke(cli, cmd))
        assert f"[parameters.{name}] = 99.0 and [matrices.{matrix}] entry" in line, line
    assert not any((tmp_path / n).exists() for n in ("r.pdf", "s.csv"))
    with pytest.raises(InputError, match="disagree"):
        api.load(bad)


def test_a_parameter_written_with_fewer_digits_agrees_with_its_matrix(files, tmp_path):
    """A hand-written 0.801 beside the matrix's 0.80097…: equal to the digits written."""
    den_1 = tomllib.load(open(files["tf"], "rb"))["parameters"]["den_1"]["value"]
    short = f"{den_1:.3g}"
    assert float(short) != den_1
    m = api.load(_set_parameter(files["tf"], tmp_path / "tf.toml", "den_1", short))
    assert m.channels["y_elev"].den[1] == den_1


# ------------------------------------------------------------------ 3. tf matrices' units
def test_tf_matrices_units_point_to_their_parameters_as_hw_does(files, tmp_path):
    doc = tomllib.load(open(files["tf"], "rb"))
    assert doc["matrices"]["num"]["unit"] == "see the num_* parameters"
    assert doc["matrices"]["den"]["unit"] == "see the den_* parameters"
    assert doc["parameters"]["den_1"]["unit"] == "1/s" and \
        doc["parameters"]["den_2"]["unit"] == "1/s^2"
    hw = tomllib.load(open(files["hw"], "rb"))
    assert hw["matrices"]["den"]["unit"] == "see the den_* parameters"
    # a file written before (den's unit "1") still reads
    old = _edit(files["tf"], tmp_path / "old.toml", 'unit = "see the den_* parameters"',
                'unit = "1"')
    assert np.allclose(api.load(old).poles, api.load(files["tf"]).poles)


# ------------------------------------------------------------------ 4. options of rig files
@pytest.mark.parametrize("extra", [["--noise"], ["--seed", "3"], ["--from-equilibrium"],
                                   ["--setup", "elevation-fixed"], ["--typical"]])
def test_rig_options_are_refused_for_a_model_kind_file(files, runner, tmp_path, extra):
    res = runner.invoke(cli, ["simulate", files["tf"], files["val"], "-o",
                              str(tmp_path / "s.csv"), *extra])
    line = _one_error_line(res)
    assert extra[0] in line and "for rig files" in line and "tf.toml" in line
    assert not (tmp_path / "s.csv").exists()
    with pytest.raises(InputError, match="for rig files"):
        api.simulate(files["ss"], files["val"], noise=True)


@pytest.mark.parametrize("extra", [["--setup", "standard"], ["--seed", "0"]])
def test_rig_options_at_their_default_values_are_refused_too(files, runner, tmp_path, extra):
    """Typed is given: ``--setup standard`` on a tf file is ignored as ``--setup banked`` is."""
    out = tmp_path / "s.csv"
    for path in (files["tf"], files["hw"]):
        line = _one_error_line(runner.invoke(cli, ["simulate", path, files["val"], "-o",
                                                   str(out), *extra]))
        assert f"{extra[0]} is for rig files" in line and os.path.basename(path) in line
        assert not out.exists()
    key = extra[0][2:]
    with pytest.raises(InputError, match=f"--{key} is for rig files"):
        api.simulate(files["ss"], files["val"],
                     **{key: extra[1] if key == "setup" else int(extra[1])})
    with pytest.raises(InputError, match="--noise is for rig files"):
        api.simulate(files["arx"], files["val"], noise=False)
    line = _one_error_line(runner.invoke(cli, ["validate", files["tf"], files["val"], "--setup",
                                               "auto"]))
    assert "--setup is for rig files" in line
    with pytest.raises(InputError, match="--setup, --typical are for rig files"):
        api.validate(files["tf"], files["val"], setup="auto", typical=False)
    assert runner.invoke(cli, ["simulate", files["tf"], files["val"], "-o", str(out)]
                         ).exit_code == 0


def test_validate_refuses_setup_and_typical_for_a_model_kind_file(files, runner):
    line = _one_error_line(runner.invoke(cli, ["validate", files["tf"], files["val"], "--setup",
                                               "elevation-fixed", "--typical"]))
    assert "--setup, --typical are for rig files" in line
    assert runner.invoke(cli, ["validate", files["tf"], files["val"]]).exit_code == 0


# ------------------------------------------------------------------ 5. units of a simulation
def test_every_kinds_simulation_has_units_in_every_header_and_keys_by_name(files, runner,
                                                                          tmp_path):
    from heli_id.io.load import load_records

    heads = {}
    for kind, path in (("rig", str(TRUTH)), ("tf", files["tf"]), ("ss", files["ss"]),
                       ("arx", files["arx"]), ("hw", files["hw"])):
        out = tmp_path / f"{kind}.csv"
        res = runner.invoke(cli, ["simulate", path, files["val"], "-o", str(out)])
        assert res.exit_code == 0, res.output
        head = next(ln for ln in out.read_text().splitlines() if not ln.startswith("#"))
        heads[kind] = head.split(",")
        assert all(re.fullmatch(r"\w+ \[[^\]]+\]", c) for c in heads[kind]), head
        sim = api.simulate(path, files["val"])
        assert list(sim.columns)[:2] == ["t", "u1"] and "y_elev" in sim.columns
        assert sim.units["t"] == "s" and sim.units["y_elev"] == "MU"
        assert load_records(str(out))[0].unit("y_elev") == "MU"
    assert heads["rig"][:4] == ["t [s]", "u1 [MU]", "u2 [MU]", "y_elev [MU]"]
    assert "elev_rate [rad/s]" in heads["rig"] and "m1a [MU]" in heads["rig"]
    assert heads["tf"] == heads["ss"] == heads["hw"] == ["t [s]", "u1 [MU]", "y_elev [MU]"]
    # ARX simulates at its decimated sample time: beside it the inputs it was driven by (the
    # record's, anti-alias filtered and decimated to those times)
    from heli_id.kinds.arx.estimator import downsample

    rec = load_records(files["val"])[0]
    arx = api.simulate(files["arx"], files["val"]).columns
    q = int(round((arx["t"][1] - arx["t"][0]) / (rec.signal("t")[1] - rec.signal("t")[0])))
    assert q > 1 and np.allclose(arx["t"], rec.signal("t")[::q])
    assert np.allclose(arx["u1"], downsample(rec.signal("u1"), q))


# ------------------------------------------------------------------ 6. infinite errors
def test_infinite_standard_errors_are_toml_floats_in_parameters_and_diagnostics(runner,
                                                                                tmp_path):
    """fit hw on the bundled PRBS log: the dead band's upper threshold is never crossed (not
    identifiable: stderr inf), and its residuals are coloured (Newey-West errors published,
    the white-noise ones in diagnostics.stderr_white): inf a TOML float in both places, a
    string only in the JSON (which has no inf)."""
    import json

    out = tmp_path / "hw.toml"
    res = runner.invoke(cli, ["fit", "hw", str(ROOT / "datasets" / "ce150-a" / "arx_prbs.csv"),
                              "--input", "u1", "--output", "y_elev", "--poles", "2", "--zeros",
                              "0", "-o", str(out), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = tomllib.load(open(out, "rb"))
    white = doc["provenance"][-1]["diagnostics"]["stderr_white"]
    infinite = [k for k, p in doc["parameters"].items() if p.get("stderr") == math.inf]
    assert "u1_upper" in infinite
    assert all(isinstance(v, float) for v in white.values())
    assert white["u1_upper"] == math.inf
    assert json.loads(res.stdout)["parameters"]["u1_upper"]["stderr"] == "inf"
    assert api.load(out).kind == "hw"


def test_a_tf_files_delay_and_extra_coefficients_must_be_its_models(files, runner, tmp_path):
    """The model simulates with the fit's delay_s and its matrices: a [parameters.delay] that
    says otherwise (a hand edit), or a den_3 beside a two-pole den (a merge of two tf files),
    described another model than the one validated."""
    est = files["est"]
    timed = tmp_path / "tfd.toml"
    res = runner.invoke(cli, ["fit", "tf", est, "--input", "u1", "--output", "y_elev",
                              "--poles", "2", "--delay", "0.1", "-o", str(timed), "--no-report"])
    assert res.exit_code == 0, res.output
    text = open(timed).read().replace("[parameters.den_1]", "[parameters.delay]\nvalue = 3.0\n"
                                      "unit = \"s\"\n\n[parameters.den_1]", 1)
    bad = tmp_path / "tf_delay.toml"
    bad.write_text(text)
    line = _one_error_line(runner.invoke(cli, ["validate", str(bad), files["val"]]))
    assert "[parameters.delay] = 3.0 s and the fit's delay_s = 0.1 s disagree" in line, line
    extra = tmp_path / "tf_den3.toml"
    extra.write_text(open(files["tf"]).read().replace(
        "[parameters.den_1]", "[parameters.den_3]\nvalue = 2.0\nunit = \"1/s^3\"\n\n"
        "[parameters.den_1]", 1))
    line = _one_error_line(runner.invoke(cli, ["validate", str(extra), files["val"]]))
    assert "[parameters.den_3] is not in [matrices.den]" in line, line
