"""What the files written through the API and the command line are: never an input (the
--params of a fit included), never a file no reader takes (fit frf's parameter file), of the
kind of the fit that wrote them, never merged with another model's, as private as the file
they replace, and a folder named as a file refused in one line."""

from __future__ import annotations

import json
import os
import shlex
import stat
from pathlib import Path

import pytest
from click.testing import CliRunner

from heli_id import api
from heli_id.cli import cli
from heli_id.errors import InputError
from heli_id.io.params import read_params

ROOT = Path(__file__).resolve().parent.parent
LAB = ROOT / "datasets" / "ce150-a"
PRBS = str(LAB / "arx_prbs.csv")


@pytest.fixture(scope="module")
def cal(tmp_path_factory) -> Path:
    """A rig experiment's parameter file (sensor calibration): the upstream --params."""
    out = tmp_path_factory.mktemp("files") / "cal.toml"
    api.fit("sensor-calibration", LAB / "calibration.csv").to_params(out)
    return out


def test_fit_writers_never_overwrite_the_params_file(cal, tmp_path):
    up = tmp_path / "cal_copy.toml"
    up.write_bytes(cal.read_bytes())
    before = up.read_bytes()
    f = api.fit("gravity-torque", LAB / "gravity_torque.csv", params=up)
    for writer in (f.to_params, f.report):
        with pytest.raises(InputError, match="would overwrite the input"):
            writer(up)
    assert up.read_bytes() == before
    frf = api.fit("frf", PRBS, input="u1", output="y_elev", params=up)
    with pytest.raises(InputError, match="would overwrite the input"):
        frf.to_table(up)
    assert up.read_bytes() == before


def test_frf_writes_no_parameter_file_through_the_api(tmp_path):
    f = api.fit("frf", PRBS, input="u1", output="y_elev")
    with pytest.raises(InputError, match="writes no parameter file"):
        f.to_params(tmp_path / "frf.toml")
    assert not (tmp_path / "frf.toml").exists()


@pytest.mark.parametrize("kind, args", [
    ("tf", ["--poles", "2", "--zeros", "0"]),
    ("arx", ["--na", "2:3"]),
    ("ss", ["--input", "u1", "--output", "y_elev", "--order", "2"]),
    ("hw", ["--input", "u1", "--output", "y_elev", "--poles", "2", "--zeros", "0"]),
])
def test_a_model_fits_file_is_its_kind_whatever_rig_parameters_it_carries(cal, tmp_path,
                                                                          kind, args):
    """fit KIND --params RIG.toml -o: the file is the fit's model (its kind, its validation),
    not the rig's the upstream parameters came from; merged with rig files it is the rig's."""
    out, val = tmp_path / f"{kind}.toml", str(LAB / "arx_prbs_validation.csv")
    res = CliRunner().invoke(cli, ["fit", kind, PRBS, "--params", str(cal), *args, "-o",
                                   str(out), "--validate", val, "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    (own,) = json.loads(res.stdout)["diagnostics"]["validation"]
    assert "k_elev" in read_params(out).parameters          # the upstream values carried
    assert api.load(out).kind == kind
    (rec,) = api.validate(out, val).records
    assert rec.fit_percent == pytest.approx(own["fit_percent"], rel=1e-6)
    merged = tmp_path / "merged.toml"
    api.merge_params([cal, out]).to_params(merged)
    assert api.load(merged).kind == "rig"
    # with a model named, the merged rig file's values go into that model, as a rig file
    # without the channel's fit does (it was refused as the CE150's)
    from heli_id.kinds import kind_of

    assert kind_of(read_params(merged), model="ce150") == "greybox"
    assert kind_of(read_params(cal), model="ce150") == "greybox"


def test_a_rig_experiments_file_with_a_model_file_as_params_is_the_rigs(tmp_path):
    tf = tmp_path / "tf.toml"
    api.fit_tf(PRBS, poles=2, zeros=0).to_params(tf)
    out = tmp_path / "cal.toml"
    api.fit("sensor-calibration", LAB / "calibration.csv", params=tf).to_params(out)
    assert api.load(out).kind == "rig"


def test_merging_two_model_kinds_is_refused_in_one_line(tmp_path, runner):
    tf, arx = tmp_path / "tf.toml", tmp_path / "arx.toml"
    api.fit_tf(PRBS, poles=2, zeros=0).to_params(tf)
    api.fit("arx", PRBS, na="2:3").to_params(arx)
    for files in ([tf, arx], [arx, tf]):
        res = runner.invoke(cli, ["params", "merge", *map(str, files), "-o",
                                  str(tmp_path / "m.toml")])
        assert res.exit_code == 1 and not (tmp_path / "m.toml").exists()
        (line,) = res.stderr.strip().splitlines()
        assert str(files[0]) in line and str(files[1]) in line
        assert "kind tf" in line and "kind arx" in line
    with pytest.raises(InputError, match="two models' files"):
        api.merge_params([tf, arx])
    api.merge_params([tf, tf])                       # one model's file twice: that model
    # two models of one kind: the later one's coefficients over the earlier one's, its extra
    # ones (den_3) left: neither model
    tf3 = tmp_path / "tf3.toml"
    api.fit_tf(PRBS, poles=3, zeros=0).to_params(tf3)
    with pytest.raises(InputError, match=r"tf3.toml \(kind tf\) and .*tf.toml \(kind tf\)"):
        api.merge_params([tf3, tf])


def test_a_replaced_file_keeps_its_permission_bits(cal, tmp_path):
    private = tmp_path / "private.toml"
    private.write_text("old")
    private.chmod(0o600)
    api.fit("sensor-calibration", LAB / "calibration.csv").to_params(private)
    assert stat.S_IMODE(private.stat().st_mode) == 0o600 and "k_elev" in private.read_text()
    new = tmp_path / "new.toml"
    api.fit("sensor-calibration", LAB / "calibration.csv").to_params(new)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask


TRUTH = str(LAB / "truth.toml")
FOLDER_OUTPUTS = [
    (["fit", "sensor-calibration", str(LAB / "calibration.csv"), "-o", "{d}.toml"], "-o"),
    (["fit", "sensor-calibration", str(LAB / "calibration.csv"), "--report", "{d}.pdf"],
     "--report"),
    (["fit", "frf", PRBS, "--input", "u1", "--output", "y_elev", "-o", "{d}.csv"], "-o"),
    (["simulate", TRUTH, PRBS, "-o", "{d}.csv"], "-o"),
    (["excite", "prbs", "--duration", "10", "--amplitude", "0.1", "--clock", "0.1", "-o",
      "{d}.csv"], "-o"),
    (["model", "linearize", TRUTH, "-o", "{d}.mat"], "-o"),
    (["model", "linearize", TRUTH, "--report", "{d}.pdf"], "--report"),
    (["report", TRUTH, "-o", "{d}.pdf"], "-o"),
    (["params", "merge", TRUTH, "-o", "{d}.toml"], "-o"),
    (["convert", PRBS, "-o", "{d}.csv"], "-o"),
    (["validate", TRUTH, str(LAB / "arx_prbs_validation.csv"), "--report", "{d}.pdf"],
     "--report"),
    (["sampling", TRUTH, "--report", "{d}.pdf"], "--report"),
]


@pytest.mark.parametrize("args, option", FOLDER_OUTPUTS)
def test_a_folder_named_as_an_output_file_is_one_line(args, option, tmp_path, runner):
    """The project's own output check speaks (exit 1, one line), not click's usage error."""
    d = tmp_path / "out"
    args = [a.format(d=d) for a in args]
    folder = next(a for a in args if a.startswith(str(d)))
    os.mkdir(folder)
    res = runner.invoke(cli, args)
    assert res.exit_code == 1, res.output + res.stderr
    (line,) = res.stderr.strip().splitlines()
    assert line == f"heli-id: error: {option} {folder}: is a folder: give a file name " \
                   "(nothing was written)"
    assert os.listdir(folder) == [] and os.listdir(tmp_path) == ["out" + folder[len(str(d)):]]


EMPTY_OUTPUTS = FOLDER_OUTPUTS + [
    (["excite", "prbs", "--duration", "10", "--amplitude", "0.1", "--clock", "0.1", "-o",
      "x.csv", "--report", "{d}"], "--report"),
    (["fit", "frf", PRBS, "--input", "u1", "--output", "y_elev", "--report", "{d}"], "--report"),
    (["batch", str(ROOT / "experiments" / "ce150-a.toml"), "--out", "{d}"], "--out"),
    (["demo", "--out", "{d}"], "--out"),
    (["demo", "--write-manifests", "{d}"], "--write-manifests"),
    (["datasets", "generate", "--out", "{d}"], "--out"),
]


@pytest.mark.parametrize("args, option", EMPTY_OUTPUTS)
def test_an_empty_output_path_is_refused_in_one_line(args, option, tmp_path, runner,
                                                     monkeypatch):
    """An empty path is refused naming the option (never taken as "not given", never a
    temporary file left in the working folder)."""
    monkeypatch.chdir(tmp_path)
    args = ["" if a.startswith("{d}") else a for a in args]
    res = runner.invoke(cli, args)
    assert res.exit_code == 1, res.output + res.stderr
    (line,) = res.stderr.strip().splitlines()
    assert line == f"heli-id: error: {option}: an empty path: give a name (nothing was written)"
    assert os.listdir(tmp_path) == []


def test_the_api_writers_refuse_an_empty_path(cal, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fit = api.fit("sensor-calibration", LAB / "calibration.csv")
    sig = api.excite("prbs", duration=5, amplitude=0.1, clock=0.1)
    for writer, name in ((fit.to_params, "to_params"), (fit.report, "report"),
                         (sig.to_csv, "to_csv"), (sig.report, "report")):
        with pytest.raises(InputError, match=rf"^{name}\(\): an empty path"):
            writer("")
    assert os.listdir(tmp_path) == []


def _pdf_text(path) -> str:
    from pypdf import PdfReader

    return " ".join(" ".join((p.extract_text() or "").split()) for p in PdfReader(path).pages)


def test_a_file_written_through_the_api_records_the_command_that_reproduces_it(tmp_path,
                                                                             runner):
    """The command recorded is the heli-id fit command line the call is, with the writer's
    own output: run, it writes the same parameters; the reports say it under 'Reproduce with'."""
    val = str(LAB / "arx_prbs_validation.csv")
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    f = api.fit("arx", PRBS, input=["u1"], output="y_elev", na="2:3", method="iv",
                validate=[val], t_start=5.0, set={"rig": "ce150-a"})
    f.to_params(a)
    command = read_params(a).provenance[-1]["command"]
    words = shlex.split(command)
    assert words[:2] == ["heli-id", "fit"] and words[-2:] == ["-o", str(a)]
    res = runner.invoke(cli, words[1:-1] + [str(b), "--no-report"])
    assert res.exit_code == 0, res.output + res.stderr
    pa, pb = read_params(a).parameters, read_params(b).parameters
    assert pa.keys() == pb.keys() and all(pa[k].value == pb[k].value for k in pa)
    f.report(tmp_path / "fit.pdf")
    text = _pdf_text(tmp_path / "fit.pdf")
    assert "Reproduce with" in text and "--report" in text.split("Reproduce with")[1]
    api.report([a], tmp_path / "lab.pdf")
    assert "Reproduce with" in _pdf_text(tmp_path / "lab.pdf")


def test_a_model_fit_carries_the_rigs_values_not_another_models(cal, tmp_path):
    """fit tf --params arx.toml: the ARX polynomials are another model, not upstream values
    the tf used; its file held them beside its own num/den (a file of neither model)."""
    arx, tf = tmp_path / "arx.toml", tmp_path / "tf.toml"
    run = CliRunner()
    res = run.invoke(cli, ["fit", "arx", PRBS, "--params", str(cal), "-o", str(arx),
                           "--no-report"])
    assert res.exit_code == 0, res.output
    res = run.invoke(cli, ["fit", "tf", PRBS, "--poles", "2", "--params", str(arx), "-o",
                           str(tf), "--no-report"])
    assert res.exit_code == 0, res.output
    got = read_params(tf)
    assert not [k for k in got.parameters if k.startswith("arx_")]
    assert not [k for k in got.matrices if k.startswith("arx_")]
    assert "k_elev" in got.parameters                   # the rig's values still carried
    assert api.load(tf).kind == "tf"


def test_a_loaded_model_takes_a_logs_path_as_it_takes_a_record(tmp_path):
    """api.load(F).simulate and .validate take a log's path as the record it holds (the
    same numbers), and a missing path is one InputError; validate's note on the fit's own
    window names its open end in words."""
    import numpy as np

    from heli_id.errors import InputError
    from heli_id.io.csv import write_csv
    from heli_id.io.load import load_records
    from test_tf import zoh_record

    t, u, y = zoh_record(seed=21)
    write_csv(tmp_path / "rec.csv", {"t": t, "u1": u, "y_elev": y})
    api.fit("tf", tmp_path / "rec.csv", poles=2, zeros=1, t_end=20.0).to_params(
        tmp_path / "tf.toml")
    m = api.load(tmp_path / "tf.toml")
    (rec,) = load_records(str(tmp_path / "rec.csv"))
    np.testing.assert_array_equal(m.simulate(str(tmp_path / "rec.csv"))["y_elev"],
                                  m.simulate(rec)["y_elev"])
    assert m.validate(tmp_path / "rec.csv").records[0].fit_percent == \
        m.validate(rec).records[0].fit_percent
    with pytest.raises(InputError, match="no such file"):
        m.simulate(str(tmp_path / "none.csv"))
    note = next(n for n in api.validate(tmp_path / "tf.toml", tmp_path / "rec.csv").notes
                if n.startswith("window"))
    assert "t = start … 20 s" in note, note


def test_a_record_outside_the_fits_own_window_says_which_window(tmp_path):
    """A record that ends before the window the file was fitted on: the refusal says the
    window is the fit's own (validate's default) and how to choose another; the whole
    record is scored when asked for; the signature shows the default."""
    import inspect

    from heli_id.errors import InputError
    from heli_id.io.csv import write_csv
    from test_tf import zoh_record

    t, u, y = zoh_record(seed=22)
    write_csv(tmp_path / "rec.csv", {"t": t, "u1": u, "y_elev": y})
    short = t < 15.0
    write_csv(tmp_path / "short.csv", {"t": t[short], "u1": u[short], "y_elev": y[short]})
    api.fit("tf", tmp_path / "rec.csv", poles=2, zeros=1, t_start=20.0).to_params(
        tmp_path / "tf.toml")
    m = api.load(tmp_path / "tf.toml")
    with pytest.raises(InputError, match="the fit's own window"):
        m.validate(tmp_path / "short.csv")
    assert m.validate(tmp_path / "short.csv", window=(None, None)).records[0].window[1] < 15
    assert inspect.signature(type(m).validate).parameters["window"].default is None
