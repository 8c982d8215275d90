"""Help a lab student can follow: every --help has an example and no reST markup, the examples
run on the bundled data, mistyped names get a suggestion, and the messages say what is wrong
and what to do."""

from __future__ import annotations

import glob
import json
import math
import os
import re
import shlex
import shutil

import click
import pytest

from heli_id import experiments
from heli_id.cli import cli, examples

from conftest import ROOT

MARKUP = re.compile(r"``|:(mod|class|func|meth|data|attr|ref|doc):`|(?<![\w`])`[^`\s][^`]*`")


def walk(cmd, ctx, path=()):
    yield path, cmd
    if isinstance(cmd, click.Group):
        for name in cmd.list_commands(ctx):
            yield from walk(cmd.get_command(ctx, name), ctx, path + (name,))


def test_every_help_has_an_example_and_no_markup(runner):
    seen = 0
    for path, _ in walk(cli, click.Context(cli)):
        res = runner.invoke(cli, [*path, "--help"], terminal_width=80)
        assert res.exit_code == 0, (path, res.output)
        text = res.output
        assert "Examples (from the top folder of a clone" in text, " ".join(path)
        assert not MARKUP.search(text), (" ".join(path), MARKUP.search(text).group(0))
        body = text.split("Options:")[0]
        assert max(len(line) for line in body.splitlines()) <= 80, " ".join(path)
        seen += 1
    assert seen >= 12 + len(experiments.names())


def test_fit_help_names_what_each_experiment_needs(runner):
    res = runner.invoke(cli, ["fit", "motor-dynamics", "--help"], terminal_width=80)
    text = " ".join(res.output.split())
    assert "Needs (--params): tau_g (fit gravity-torque), a1, b1 (fit motor-static), I_elev, " \
           "B_elev (fit body-dynamics)" in text
    assert "With --motor side: needs tau_gext (fit gravity-torque --axis azim)" in text
    assert "Gives: T1 [s], n1." in text


def test_lists_and_formulas_keep_their_lines(runner):
    res = runner.invoke(cli, ["fit", "body-dynamics", "--help"], terminal_width=80)
    lines = res.output.splitlines()
    items = [ln for ln in lines if ln.lstrip().startswith("- ")]
    assert [i.split(":")[0].strip() for i in items] == ["- peaks (manual 3.4.1)", "- linear",
                                                       "- nonlinear (default, manual 3.4.2)"]
    assert any(ln.startswith("      I·δψ'' + Bψ·δψ' + τg·cos ψ̄·δψ = 0") for ln in lines)


@pytest.mark.parametrize("args, suggestion", [
    (["fit", "sensor-calibraton"], "Did you mean 'sensor-calibration'?"),
    (["simulat"], "Did you mean 'simulate'?"),
    (["model", "linearise"], "Did you mean 'linearize'?"),
])
def test_mistyped_commands_get_a_suggestion(runner, args, suggestion):
    res = runner.invoke(cli, args)
    assert res.exit_code == 2 and suggestion in res.output + (res.stderr or "")


def _shown_examples(text: str) -> list[str]:
    """The example commands a --help shows, continued lines joined, comments dropped."""
    block = text.split("Examples (from the top folder of a clone, on the bundled data):")[1]
    out, cur = [], ""
    for line in block.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        cur += (" " if cur else "") + line.rstrip("\\").strip()
        if not line.endswith("\\"):
            out.append(cur)
            cur = ""
    return out


def test_the_examples_shown_are_the_ones_run(runner):
    """What a user pastes from a --help is a command the suite runs (a broken line or a
    comment swallowed by a continuation would differ)."""
    run = {" ".join(shlex.split(c, comments=True)) for c in examples.runnable()}
    for path, _ in walk(cli, click.Context(cli)):
        shown = _shown_examples(runner.invoke(cli, [*path, "--help"], terminal_width=80).output)
        assert shown, path
        for cmd in shown:
            assert " ".join(shlex.split(cmd, comments=True)) in run | {"heli-id demo"}, (path, cmd)


def test_the_examples_run(demo, tmp_path, monkeypatch, runner):
    """Every command's examples, in order, in a folder laid out as a clone (datasets,
    experiments, and the demo's reports). The batch examples' output folder starts as a copy
    of the demo's: the demo identified the same rigs from the same manifests, so the batch
    reuses their runs (tests/test_batch.py identifies a rig afresh with --jobs 2)."""
    assert demo[0].exit_code == 0, demo[0].output
    for name in ("datasets", "experiments"):
        os.symlink(ROOT / name, tmp_path / name)
    os.symlink(demo[1], tmp_path / "reports")
    shutil.copytree(demo[1], tmp_path / "batch")
    monkeypatch.chdir(tmp_path)
    ran = 0
    for line in examples.runnable():
        argv = shlex.split(line, comments=True)
        assert argv[0] == "heli-id", line
        if argv[1:] == ["demo"]:
            continue                                    # the fixture ran it
        args = [a for arg in argv[1:] for a in (sorted(glob.glob(arg)) or [arg])]
        res = runner.invoke(cli, args)
        assert res.exit_code == 0, (line, res.output, res.stderr)
        ran += 1
    assert ran >= 40


# ------------------------------------------------------------------ messages
def _err(res) -> str:
    return (res.stderr or "") + res.output


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """cal.toml … body.toml of the bundled CE150 (no reports)."""
    from click.testing import CliRunner

    d = tmp_path_factory.mktemp("chain")
    c = ROOT / "datasets" / "ce150-a"
    r = CliRunner()
    for args in (["sensor-calibration", c / "calibration.csv", "-o", d / "cal.toml"],
                 ["gravity-torque", c / "gravity_torque.csv", "--params", d / "cal.toml",
                  "-o", d / "grav.toml"],
                 ["motor-static", c / "motor_static.csv", "--params", d / "grav.toml",
                  "-o", d / "motor.toml"]):
        res = r.invoke(cli, ["fit", *map(str, args), "--no-report"])
        assert res.exit_code == 0, res.output
    return d


@pytest.mark.parametrize("header, row, experiment, expected", [
    ("Axis,Angle [deg],Y", "elev,0,0.1", "sensor-calibration",
     "column 'Axis', line 2: 'elev' is not a number; names are case-sensitive: rename 'Axis' "
     "to 'axis'"),
    ("axis,Angle [deg],y", "elev,0,0.1", "sensor-calibration",
     "missing column 'angle' (columns: Angle, y, axis); names are case-sensitive: rename "
     "'Angle' to 'angle'"),
    ("u1,elev (deg)", "0.3,1", "body-dynamics",
     "units go in square brackets: write 'elev [deg]'"),
])
def test_header_mistakes_are_named(runner, tmp_path, chain, header, row, experiment, expected):
    f = tmp_path / "log.csv"
    f.write_text(f"{header}\n{row}\n{row}\n")
    res = runner.invoke(cli, ["fit", experiment, str(f), "--params", str(chain / "motor.toml"),
                              "--no-report"])
    assert res.exit_code == 1 and expected in _err(res), _err(res)


@pytest.mark.parametrize("args, expected", [
    (["body-dynamics", "body_dynamics_azim.csv"],
     "holds the azimuth ('y_azim'), not the elevation: give --axis azim"),
    (["motor-dynamics", "motor_dynamics_side.csv"],
     "holds the azimuth ('y_azim'), not the elevation: give --motor side"),
    (["gravity-torque", "gravity_torque.csv", "--axis", "azim"],
     "holds the elevation ('y_elev'), not the azimuth: give --axis elev (the default)"),
])
def test_the_other_axis_file_says_which_option(runner, chain, args, expected):
    res = runner.invoke(cli, ["fit", args[0], str(ROOT / "datasets" / "ce150-a" / args[1]),
                              *args[2:], "--params", str(chain / "motor.toml"), "--no-report"])
    assert res.exit_code == 1 and expected in _err(res), _err(res)


def test_a_toml_given_as_data_says_what_it_is(runner, chain):
    for f, what in ((chain / "cal.toml", "this is a heli-id parameter file: give it with "
                                         "--params"),
                    (ROOT / "experiments" / "ce150-a.toml", "this is a batch manifest: run it "
                                                           "with heli-id batch")):
        res = runner.invoke(cli, ["fit", "sensor-calibration", str(f), "--no-report"])
        assert res.exit_code == 1 and what in _err(res), _err(res)


def test_time_window_messages(runner, chain):
    f = str(ROOT / "datasets" / "ce150-a" / "body_dynamics_06.csv")
    base = ["fit", "body-dynamics", f, "--params", str(chain / "motor.toml"), "--no-report"]
    res = runner.invoke(cli, base + ["--t-start", "100"])
    assert res.exit_code == 1 and "no samples with --t-start 100 s (the record spans 0 to " \
        "39.99 s)" in _err(res) and "None" not in _err(res)
    res = runner.invoke(cli, base + ["--t-start", "5", "--t-end", "2"])
    assert res.exit_code == 1 and "--t-start 5 s is not before --t-end 2 s" in _err(res)


def test_every_missing_upstream_parameter_at_once(runner, chain):
    res = runner.invoke(cli, ["fit", "gyro-gain", str(ROOT / "datasets" / "ce150-a" / "gyro.csv"),
                              "--params", str(chain / "cal.toml"), "--no-report"])
    assert res.exit_code == 1
    assert "gyro-gain needs tau_g (fit gravity-torque), a1, b1 (fit motor-static), I_elev, " \
           "B_elev (fit body-dynamics): give the parameter file(s) holding them with --params" \
        in " ".join(_err(res).split())


def test_a_parameter_file_name_must_end_in_toml(runner, tmp_path):
    res = runner.invoke(cli, ["fit", "sensor-calibration",
                              str(ROOT / "datasets" / "ce150-a" / "calibration.csv"),
                              "--output", str(tmp_path / "elev")])
    assert res.exit_code == 1 and "give a name ending in .toml" in _err(res)
    assert not list(tmp_path.iterdir())


def test_terminal_output_units_and_written_files(runner, chain, tmp_path):
    c = ROOT / "datasets" / "ce150-a"
    res = runner.invoke(cli, ["fit", "motor-dynamics", str(c / "motor_dynamics.csv"), "--params",
                              str(chain / "motor.toml"), "--init", "T1=0.3", "--no-report"])
    # motor-dynamics needs the body dynamics: the chain lacks them, and says so
    assert res.exit_code == 1 and "I_elev, B_elev (fit body-dynamics)" in _err(res)
    res = runner.invoke(cli, ["fit", "arx", str(c / "arx_prbs.csv"), "--input", "u1", "--output",
                              "y_elev", "--figures", str(tmp_path / "figs"), "--format", "svg",
                              "--validate", str(c / "arx_prbs_validation.csv")])
    assert res.exit_code == 0, _err(res)
    lines = res.output.splitlines()
    coef = [ln for ln in lines if "arx_y_elev_a1 =" in ln][0]
    assert not coef.rstrip().endswith(" 1"), coef            # no unit "1" appended
    assert "fit (simulation on the estimation record)" in res.output
    assert f"validation on {c / 'arx_prbs_validation.csv'} [" in res.output
    wrote = [ln for ln in lines if ln.strip().startswith("wrote")][0]
    figs = sorted(os.path.join(str(tmp_path / "figs"), f) for f in os.listdir(tmp_path / "figs"))
    assert figs and all(f in wrote for f in figs)


def test_typical_values_and_the_recommended_sampling_period(runner, demo, tmp_path):
    rig = str(demo[1] / "ce150-a" / "params.toml")
    res = runner.invoke(cli, ["sampling", rig])
    assert res.exit_code == 0
    rec = [ln for ln in res.output.splitlines() if ln.startswith("recommended: Ts = ")]
    assert rec and "tightest is" in rec[0]
    # the largest round value within every channel's bound
    out = json.loads(runner.invoke(cli, ["sampling", rig, "--json"]).output)
    bounds = [r["bode_Ts_s"] for r in out["sampling"].values() if "bode_Ts_s" in r] + \
        [r["step_Ts_range_s"][1] for r in out["sampling"].values() if "step_Ts_range_s" in r]
    ts = out["recommended"]["Ts_s"]
    k = math.floor(math.log10(min(bounds)))
    nice = [n * 10.0 ** e for e in (k - 1, k) for n in (1, 2, 2.5, 5)]
    assert ts == pytest.approx(max(v for v in nice if v <= min(bounds)), rel=1e-9)
    part = tmp_path / "part.toml"
    from heli_id.io.params import read_params

    ps = read_params(rig)
    for k in ("K_r", "T0r", "Tpr"):
        del ps.parameters[k]
    ps.write(part)
    res = runner.invoke(cli, ["model", "linearize", str(part), "--typical"])
    assert res.exit_code == 0
    assert "the manual's typical values for what" in _err(res) and "K_r = 0.00162 N*m/MU" in \
        _err(res)


def test_a_tf_file_simulates_validates_and_is_no_rig_model(runner, tmp_path):
    """A fit tf file is its kind's model: simulate and validate take it (its transfer
    function from rest, the record's own initial state); model linearize, which linearises a
    rig's model, says what the file is and what to do with it."""
    c = ROOT / "datasets" / "ce150-a"
    tf = tmp_path / "tf.toml"
    res = runner.invoke(cli, ["fit", "tf", str(c / "motor_dynamics_side.csv"), "--input", "u2",
                              "--output", "y_azim", "--poles", "2", "-o", str(tf), "--no-report"])
    assert res.exit_code == 0, _err(res)
    res = runner.invoke(cli, ["simulate", str(tf), str(c / "motor_dynamics_side.csv"), "-o",
                              str(tmp_path / "s.csv")])
    assert res.exit_code == 0, _err(res)
    from heli_id.io.load import load_records

    sim, log = (load_records(str(p))[0] for p in (tmp_path / "s.csv",
                                                   c / "motor_dynamics_side.csv"))
    assert set(sim.columns) == {"t", "u2", "y_azim"} and sim.n == log.n
    res = runner.invoke(cli, ["model", "linearize", str(tf)])
    assert res.exit_code == 1 and "a fit tf parameter file (one channel's transfer " \
        "function, not a rig model): check it on another record with heli-id validate" \
        in _err(res), _err(res)
    res = runner.invoke(cli, ["validate", str(tf), str(c / "motor_dynamics_side.csv")])
    assert res.exit_code == 0 and "validation" in res.output and "x0 estimate" in res.output, \
        _err(res)


def test_plain_text_of_the_docstrings():
    from heli_id.cli.help import plain

    text = plain('''Torque τ = a*u*|u| [N*m] (``--motor side``, :class:`~heli_id.io.Record`,
    :math:`T_s < 0.1`).

    - first item, wrapped
      over two lines
    - second: x = 2·y

        F = k·u

    A sentence whose wrapped line starts with a year
    2019. is not a list.''')
    assert "a*u*|u| [N*m] (--motor side, Record, T_s < 0.1)" in " ".join(text.split())
    assert "- first item, wrapped over two lines\n- second: x = 2·y" in text
    assert "\b\n    F = k·u" in text
    assert "\b" not in text.split("F = k·u")[1]          # the last paragraph flows
