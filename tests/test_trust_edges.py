"""Issue 33: every edge the command line guards, the Python API, the parameter files, the cache
and the batch folder guard too. Each refusal is one line (exit status 1, no traceback, no file
written); each test here failed on the code before the fix."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from heli_id.cli import cli
from heli_id.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
LAB = ROOT / "datasets" / "ce150-a"
VALIDATION = str(LAB / "arx_prbs_validation.csv")


def one_line(res, out: Path | None = None) -> str:
    """A refusal: exit 1, no traceback, the error in one line (the last on stderr), and the
    output not written."""
    text = res.output + (res.stderr if res.stderr_bytes is not None else "")
    assert res.exit_code == 1, text
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in text, text
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("heli-id: error:")]
    assert len(errors) == 1, res.stderr
    if out is not None:
        assert not out.exists(), out
    return errors[0]


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """Parameter files of fit tf, arx and ss on the bundled lab's PRBS record."""
    from click.testing import CliRunner

    d = tmp_path_factory.mktemp("fitted")
    run = CliRunner()
    data = str(LAB / "arx_prbs.csv")
    common = [data, "--input", "u1", "--output", "y_elev", "--no-report"]
    files = {}
    for kind, extra in (("tf", ["--poles", "2", "--zeros", "1"]), ("arx", []),
                        ("ss", ["--order", "2"])):
        files[kind] = d / f"{kind}.toml"
        res = run.invoke(cli, ["fit", kind, *common, *extra, "-o", str(files[kind])])
        assert res.exit_code == 0, res.output
    return files


# ------------------------------------------------------------------ a parameter file runs code
def _greybox_file(tmp_path: Path, model: dict) -> Path:
    doc = {"heli_id": {"schema": 1, "version": "0", "created": "2026-01-01T00:00:00Z"},
           "rig": {"id": "ce150-a", "kind": "unknown"},
           "parameters": {"k": {"value": 1.0, "stderr": 0.1, "unit": "1/s",
                                "experiment": "greybox"}},
           "provenance": [{"experiment": "greybox", "diagnostics": {"model": model}}]}
    f = tmp_path / "g.toml"
    f.write_text(tomli_w.dumps(doc))
    return f


@pytest.mark.parametrize("how", ["no hash", "wrong hash", "as a name"])
def test_a_recorded_model_path_never_runs_on_its_own_word(runner, tmp_path, how):
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.py"
    evil.write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    model = {"no hash": {"path": str(evil)},
             "wrong hash": {"path": str(evil), "sha256": "0" * 64},
             "as a name": {"name": str(evil)}}[how]
    res = runner.invoke(cli, ["validate", str(_greybox_file(tmp_path, model)), VALIDATION])
    line = one_line(res)
    assert not marker.exists(), line
    assert "--model" in line


def test_a_model_file_runs_as_the_bytes_it_was_hashed_from(tmp_path):
    """The hash checked is of the very bytes executed (not a second read of the file)."""
    import hashlib

    from heli_id.models.modelfile import load_model

    f = tmp_path / "m.py"
    f.write_text("STATES = ['x']\n")
    with pytest.raises(InputError, match="changed since the fit"):
        load_model(str(f), sha256=hashlib.sha256(b"something else").hexdigest())


# ------------------------------------------------------------------ the guarded TOML read
DEEP = "x = " + "[" * 3000 + "]" * 3000 + "\n"


def _deep(tmp_path: Path, base: Path | None = None) -> Path:
    f = tmp_path / "deep.toml"
    f.write_text((base.read_text() if base else "") + "\n[deep]\n" + DEEP)
    return f


@pytest.mark.parametrize("cmd", ["validate", "params merge", "fit --params", "linearize",
                                 "sampling", "batch"])
def test_deep_nesting_is_one_line_in_every_toml_read(runner, tmp_path, fitted, cmd):
    f = str(_deep(tmp_path, fitted["tf"]))
    out = tmp_path / "o.toml"
    args = {"validate": ["validate", f, VALIDATION],
            "params merge": ["params", "merge", f, "-o", str(out)],
            "fit --params": ["fit", "sensor-calibration", str(LAB / "calibration.csv"),
                             "--params", f, "-o", str(out), "--no-report"],
            "linearize": ["model", "linearize", f],
            "sampling": ["sampling", f],
            "batch": ["batch", f, "--out", str(tmp_path / "b")]}[cmd]
    assert "nested deeper" in one_line(runner.invoke(cli, args), out)


def test_toml_reads_refuse_fifos_and_oversized_files(tmp_path):
    from heli_id.io.params import load_toml

    fifo = tmp_path / "p.toml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        load_toml(str(fifo), "parameter file")                 # no writer: would block
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(4 * 2**30)                                # sparse: nothing on disk
    with pytest.raises(InputError, match="over the limit"):
        load_toml(str(big), "parameter file")


def _edit(src: Path, dst: Path, fn) -> Path:
    doc = tomllib.loads(src.read_text())
    fn(doc)
    dst.write_text(tomli_w.dumps(doc))
    return dst


def _set(path: str, value):
    def fn(doc):
        node = doc
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
        if keys[0] == "matrices" and keys[-1] == "value":
            node.pop("stderr", None)              # its errors go with it: the shape is tested
    return fn


def _drop_all(doc):
    doc["parameters"] = {}
    doc.pop("matrices", None)


def _provenance(key: str, value):
    """The last provenance entry's ``key`` set to ``value`` (a hand edit)."""
    def fn(doc):
        doc["provenance"][-1][key] = value
    return fn


EDITS = [
    ("tf", "parameters an array", _set("parameters", [1.0, 2.0]), "table of"),
    ("tf", "no parameters", _drop_all, "no parameters"),
    ("tf", "coefficient in kg", _set("parameters.num_1.unit", "kg"), "unit 'kg'"),
    ("tf", "a million den entries", _set("matrices.den.value", [1.0] + [0.5] * 10**6),
     "entries"),
    ("tf", "den's list in kg", _set("matrices.den.unit", "kg"), "dimensionless"),
    ("arx", "a1 in kg", _set("parameters.arx_y_elev_a1.unit", "kg"), "dimensionless"),
    ("tf", "den of 25 poles", _set("matrices.den.value", [1.0] + [0.5] * 25), "den"),
    ("tf", "NaN in num", _set("matrices.num.value", [float("nan"), 1.0]), "finite"),
    ("tf", "a string in den", _set("matrices.den.value", [1.0, "a", 2.0]), "not a number"),
    ("tf", "x0 of the wrong length", _set("matrices.x0.value", [0.0]), "x0"),
    ("arx", "a million A entries", _set("matrices.arx_A_y_elev.value", [1.0] + [0.0] * 10**6),
     "entries"),
    ("arx", "A not monic", _set("matrices.arx_A_y_elev.value", [2.0, 0.1]), "monic"),
    ("arx", "A a matrix", _set("matrices.arx_A_y_elev.value", [[1.0, 0.1], [0.0, 1.0]]),
     "coefficients"),
    ("ss", "ragged A", _set("matrices.A.value", [[1.0, 2.0], [3.0]]), "rectangular"),
    ("ss", "strings in A", _set("matrices.A.value", [[1.0, "a"], [0.0, 1.0]]),
     "not a number"),
    ("ss", "A of 3 states", _set("matrices.A.value", np.eye(3).tolist()), "[matrices.B]"),
    ("ss", "A not square", _set("matrices.A.value", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
     "square"),
    ("ss", "C of 3 states", _set("matrices.C.value", [[1.0, 0.0, 0.0]]), "[matrices.C]"),
    ("ss", "D of 1e200", _set("matrices.D.value", [[1e200]]), "finite"),
    ("ss", "inf in A", _set("matrices.A.value", [[float("inf"), 0.0], [0.0, -1.0]]), "finite"),
    ("ss", "negative Ts", _set("matrices.A.Ts", -0.01), "sample time"),
    ("ss", "stderr of another shape", _set("matrices.A.stderr", [1.0]), "shape"),
    # provenance read back as the fit wrote it (these were tracebacks where it is read)
    ("tf", "options a string", _provenance("options", "x"), "options must be a table"),
    ("ss", "diagnostics an array", _provenance("diagnostics", [1]),
     "diagnostics must be a table"),
    ("arx", "matrices a number", _provenance("matrices", 5), "matrices must be an array"),
    ("tf", "matrices not names", _provenance("matrices", [1, 2]), "matrices' names"),
]


@pytest.mark.parametrize("kind, what, fn, says", EDITS, ids=[e[1] for e in EDITS])
def test_a_bad_parameter_file_is_one_line_through_its_schema(runner, tmp_path, fitted, kind,
                                                             what, fn, says):
    f = _edit(fitted[kind], tmp_path / f"{kind}.toml", fn)
    line = one_line(runner.invoke(cli, ["validate", str(f), VALIDATION]))
    assert str(f) in line and says in line, line


def test_the_fitted_files_still_validate(runner, fitted):
    for kind in ("tf", "arx", "ss"):
        res = runner.invoke(cli, ["validate", str(fitted[kind]), VALIDATION])
        assert res.exit_code == 0, (kind, res.output, res.stderr)


# ------------------------------------------------------------------ the cache
def _entry(folder: Path, key: str, value) -> None:
    from heli_id import __version__
    from heli_id.workflows.batch import cache

    import hashlib
    import io

    buf = io.BytesIO()
    np.savez(buf)
    blob = buf.getvalue()
    par = {"value": value, "stderr": 0.001, "unit": "N*m", "experiment": "gravity-torque"}
    doc = {"format": cache.FORMAT, "schema": cache.SCHEMA, "version": __version__, "key": key,
           "experiment": "gravity-torque", "rig_id": "r", "rig_kind": "ce150",
           "arrays_sha256": hashlib.sha256(blob).hexdigest(),
           "result": {"parameters": {"tau_g": par}, "diagnostics": {}, "matrices": {},
                      "warnings": [], "notes": [], "options": {}, "upstream_used": {},
                      "tables": [], "figures": []},
           "provenance": {"experiment": "gravity-torque"}}
    doc["entry_sha256"] = cache.entry_digest(key, doc, blob)      # the forger recomputes it
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "arrays.npz").write_bytes(blob)
    (folder / "entry.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("value, says", [("nan", "not a number"), (float(-1.0), "positive"),
                                         (1e200, "finite")])
def test_a_forged_cache_entry_is_checked_like_a_parameter_file(tmp_path, value, says):
    from heli_id.workflows.batch import cache

    _entry(tmp_path / "run", "k", value)
    with pytest.raises(cache.CacheMiss, match=says):
        cache.load(str(tmp_path / "run"), "k")
    _entry(tmp_path / "good", "k", 0.038)                          # the same entry, honest
    assert cache.load(str(tmp_path / "good"), "k").result.parameters["tau_g"].value == 0.038


@pytest.mark.parametrize("part", ["entry.json", "arrays.npz"])
def test_an_oversized_or_fifo_cache_file_is_a_miss_not_a_hang(tmp_path, part):
    from heli_id.workflows.batch import cache

    _entry(tmp_path / "run", "k", 0.038)
    f = tmp_path / "run" / part
    f.unlink()
    os.mkfifo(f)
    with pytest.raises(cache.CacheMiss, match="not a regular file"):
        cache.load(str(tmp_path / "run"), "k")
    f.unlink()
    with open(f, "wb") as fh:
        fh.truncate(4 * 2**30 + 1)
    with pytest.raises(cache.CacheMiss, match="over the limit"):
        cache.load(str(tmp_path / "run"), "k")


def test_a_fifo_report_key_does_not_hang(tmp_path):
    from heli_id.workflows.batch.reports import draw_if_changed

    pdf = tmp_path / "r.pdf"
    os.mkfifo(tmp_path / ".r.pdf.key")
    drawn = []
    lines = []
    assert draw_if_changed(str(pdf), {"a": 1}, lambda: drawn.append(1), say=lines.append)
    assert drawn and "unreadable" in lines[0]


# ------------------------------------------------------------------ the batch
def _calibration_manifest(tmp_path: Path, name: str = "calibration") -> Path:
    data = tmp_path / "calibration.csv"
    shutil.copy(LAB / "calibration.csv", data)
    m = tmp_path / "m.toml"
    m.write_text(f'[rig]\nid = "lab-a"\nkind = "ce150"\n\n[[run]]\nname = "{name}"\n'
                 'experiment = "sensor-calibration"\ndata = ["calibration.csv"]\n')
    return m


def test_a_failed_rerun_keeps_the_last_good_result_said_stale(tmp_path):
    from heli_id.io.params import read_params
    from heli_id.workflows.batch import run_batch

    m, out = _calibration_manifest(tmp_path), tmp_path / "out"
    first = run_batch([str(m)], str(out))
    good = read_params(out / "lab-a" / "params.toml").parameters
    assert good and not first[0].failed
    (tmp_path / "calibration.csv").unlink()                       # the data unreachable
    again = run_batch([str(m)], str(out))
    status = again[0].statuses[0]
    assert status.state == "failed" and "stale" in status.message, status
    kept = read_params(out / "lab-a" / "params.toml")
    assert {k: p.value for k, p in kept.parameters.items()} == \
        {k: p.value for k, p in good.items()}
    assert any("stale" in str(p.get("stale", "")) for p in kept.provenance)


@pytest.mark.parametrize("text, says", [
    ('[rig]\nid = "summary.csv"\n[[run]]\nexperiment = "sensor-calibration"\ndata = ["c.csv"]\n',
     "the batch writes"),
    ('[rig]\nid = "a"\n[[run]]\nname = ""\nexperiment = "sensor-calibration"\ndata = ["c.csv"]\n',
     "give the run a name"),
    ('[rig]\nid = "a"\n[[run]]\nname = "x"\nexperiment = "sensor-calibration"\ndata = ["c.csv"]'
     '\n[[run]]\nname = "x"\nexperiment = "gravity-torque"\ndata = ["c.csv"]\n', "twice"),
])
def test_batch_names_are_refused_in_one_line(runner, tmp_path, text, says):
    m = tmp_path / "m.toml"
    m.write_text(text)
    assert says in one_line(runner.invoke(cli, ["batch", str(m), "--out", str(tmp_path / "o")]))
    assert not (tmp_path / "o" / "summary.csv").exists()


def test_an_empty_scheduler_is_refused(runner, tmp_path):
    m = _calibration_manifest(tmp_path)
    line = one_line(runner.invoke(cli, ["batch", str(m), "--scheduler", "",
                                        "--out", str(tmp_path / "o")]))
    assert "--scheduler" in line and not (tmp_path / "o" / "lab-a").exists()


@pytest.mark.parametrize("via", ["inside", "symlink"])
def test_a_model_file_inside_the_output_folder_is_never_run(runner, tmp_path, via):
    out = tmp_path / "o"
    out.mkdir()
    marker = tmp_path / "ran"
    (out / "evil.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    model = "o/evil.py"
    if via == "symlink":
        (tmp_path / "nice.py").symlink_to(out / "evil.py")
        model = "nice.py"
    shutil.copy(LAB / "arx_prbs.csv", tmp_path / "d.csv")
    m = tmp_path / "m.toml"
    m.write_text(f'[rig]\nid = "a"\n[[run]]\nexperiment = "greybox"\ndata = ["d.csv"]\n'
                 f'options = {{ model = "{model}" }}\n')
    line = one_line(runner.invoke(cli, ["batch", str(m), "--out", str(out)]))
    assert "output folder" in line and not marker.exists()


WORKER = """
import os, sys, time
from heli_id.workflows import batch

def slow(*args):
    print(os.getpid(), flush=True)
    time.sleep(40)
    open(sys.argv[1] + str(os.getpid()), "w").write("written after the batch died")

batch._one_rig = slow
batch._in_processes([(str(i), "o", False, None, 3.0) for i in range(2)], 2)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return not any(ln.startswith("State:") and "Z" in ln.split()[1] for ln in fh)
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_batch_workers_die_with_a_killed_batch(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-c", WORKER, str(tmp_path / "late-")], env=env,
                         stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        pids = []                       # the workers' pids; anything else said is skipped
        while len(pids) < 2:
            line = p.stdout.readline()
            if not line:
                break
            if line.strip().isdigit():
                pids.append(int(line))
        assert len(pids) == 2, pids
        os.kill(p.pid, signal.SIGKILL)                    # no handler of the batch runs
        p.wait()
        deadline = time.monotonic() + 30                  # a hang guard, not a timing test
        while any(_alive(q) for q in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        survivors = [q for q in pids if _alive(q)]
        assert not survivors, survivors
        assert not list(tmp_path.glob("late-*"))
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)              # our own group only
        except ProcessLookupError:
            pass


# ------------------------------------------------------------------ the Python API writes
@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("lab")
    for f in ("truth.toml", "arx_prbs.csv"):
        shutil.copy(LAB / f, d / f)
    return d


def test_every_api_writer_checks_its_output_as_the_cli(lab):
    from heli_id import api

    rig, inputs = lab / "truth.toml", lab / "arx_prbs.csv"
    before = {f: f.read_bytes() for f in (rig, inputs)}
    sim = api.simulate(rig, inputs)
    lin = api.linearize(rig, elev=0.2)
    fit = api.fit("tf", inputs, poles=2, zeros=1)
    writes = [(sim.to_csv, inputs, "overwrite the input"), (sim.to_csv, lab / "s.toml", ".csv"),
              (lin.to_mat, rig, "overwrite the input"), (lin.to_mat, lab / "l.csv", ".mat"),
              (fit.to_params, lab / "x.csv", ".toml"), (fit.report, lab / "r.toml", ".pdf"),
              (fit.to_params, inputs, "overwrite the input")]
    for writer, path, says in writes:
        with pytest.raises(InputError, match=says.replace(".", r"\.")):
            writer(path)
    assert {f: f.read_bytes() for f in (rig, inputs)} == before
    assert not any((lab / n).exists() for n in ("s.toml", "l.csv", "x.csv", "r.toml"))


@pytest.mark.parametrize("kw, name", [({"set": "a"}, "set"), ({"t_start": "a"}, "t_start"),
                                      ({"poles": 2.5}, "poles"), ({"init": [1]}, "init")])
def test_api_keywords_of_the_wrong_type_are_a_type_error_naming_them(kw, name):
    from heli_id import api

    with pytest.raises(TypeError, match=f"'{name}'"):
        api.fit("tf", str(LAB / "arx_prbs.csv"), **kw)


def test_api_data_that_is_not_a_path_is_a_type_error():
    from heli_id import api

    with pytest.raises(TypeError, match="data must be a path"):
        api.fit("tf", {"t": [0.0, 1.0]})


# ------------------------------------------------------------------ commands and options
PRBS = str(LAB / "arx_prbs.csv")
OPTIONS = [
    (["fit", "tf", PRBS, "--poles", "50"], "poles"),
    (["fit", "tf", PRBS, "--poles", "2", "--zeros", "1", "--delay", "1e9"], "--delay"),
    (["fit", "tf", PRBS, "--input", "u1", "--output", "u1"], "already given"),
    (["fit", "tf", PRBS, "--input", "t"], "time column"),
    (["fit", "ss", PRBS, "--input", "u1", "--input", "u1", "--output", "y_elev"],
     "already given"),
    (["fit", "arx", PRBS, "--na", "1:1000"], "--na"),
    (["fit", "frf", PRBS, "--method", "etfe", "--segment", "1"], "--segment"),
    (["fit", "frf", PRBS, "--method", "etfe", "--segment", "100000000"], "--segment"),
    (["fit", "frf", PRBS, "--method", "spa", "--lags", "0"], "--lags"),
    (["fit", "frf", PRBS, "--method", "spa", "--lags", "100000000"], "--lags"),
    # a delay past the record: its response is never seen (ss, hw ran on into LAPACK / a
    # fit of nothing)
    (["fit", "ss", PRBS, "--input", "u1", "--output", "y_elev", "--delay", "u1=1e4"],
     "--delay u1=10000 s: not shorter than the record"),
    (["fit", "hw", PRBS, "--input", "u1", "--output", "y_elev", "--delay", "1e4"],
     "--delay 10000 s: not shorter than the record"),
    # shorter than the record, but the input delayed so never moves within it
    (["fit", "tf", PRBS, "--delay", "149.8"], "u1 delayed so does not move within"),
    (["fit", "ss", PRBS, "--input", "u1", "--output", "y_elev", "--delay", "u1=149.8"],
     "u1 delayed so does not move within"),
    # a start that is not a number a file can hold (hw ran LAPACK on it, or wrote a file
    # nothing reads back)
    (["fit", "hw", PRBS, "--input", "u1", "--output", "y_elev", "--init", "den_1=nan"],
     "--init den_1=nan: a starting value is a finite number"),
    (["fit", "tf", PRBS, "--init", "den_1=1e300"], "magnitude at most 1e+150"),
]


@pytest.mark.parametrize("args, says", OPTIONS,
                         ids=[" ".join(a[1:2] + a[3:]) for a, _ in OPTIONS])
def test_absurd_options_are_refused_in_one_line(runner, tmp_path, args, says):
    out = tmp_path / ("o.csv" if args[1] == "frf" else "o.toml")   # each -o as its writer's
    assert says in one_line(runner.invoke(cli, args + ["-o", str(out), "--no-report"]), out)


def test_the_same_record_given_twice_is_said(runner, tmp_path):
    """Its information would count twice (standard errors √2 too small) without a word."""
    copy = tmp_path / "copy.csv"
    shutil.copy(PRBS, copy)
    res = runner.invoke(cli, ["fit", "ss", PRBS, str(copy), "--input", "u1", "--output",
                              "y_elev", "--order", "2", "--no-report"])
    assert res.exit_code == 0, res.output
    assert f"{copy} holds the same samples as {PRBS}" in res.stderr.replace("\n", " ")


def test_a_constant_output_is_refused_not_fitted_to_nan(runner, tmp_path):
    f = tmp_path / "flat.csv"
    t = np.arange(400) * 0.01
    u = np.sign(np.sin(2 * np.pi * 0.7 * t))
    f.write_text("t,u1,y_elev\n" + "".join(f"{float(a)!r},{float(b)!r},0.25\n"
                                           for a, b in zip(t, u)))
    for kind, extra in (("tf", []), ("ss", ["--order", "2"])):
        out = tmp_path / f"{kind}.toml"
        line = one_line(runner.invoke(cli, ["fit", kind, str(f), *extra, "-o", str(out),
                                            "--no-report"]), out)
        assert "constant" in line


EXCITE = [["--dt", "0"], ["--dt", "1e-9"], ["--duration", "1e12"], ["--amplitude", "nan"],
          ["--amplitude", "inf"], ["--amplitude", "1e200"], ["--offset", "nan"],
          ["--period", "0"], ["--column", "t"], ["--column", "a,b"], ["--column", "a\nb"]]


@pytest.mark.parametrize("extra", EXCITE, ids=[" ".join(e) for e in EXCITE])
def test_excite_refuses_absurd_signals_before_writing(runner, tmp_path, extra):
    out = tmp_path / "u.csv"
    base = {"--amplitude": "0.2", "--duration": "10"}
    args = ["excite", "multisine", "--f-min", "0.1", "--f-max", "5", "-o", str(out)]
    for k, v in base.items():
        if k not in extra:
            args += [k, v]
    one_line(runner.invoke(cli, args + extra), out)


@pytest.mark.parametrize("elev", ["nan", "1e200", "10", "-1.6"])
def test_linearize_refuses_a_setpoint_off_the_rig(runner, tmp_path, elev):
    out = tmp_path / "l.mat"
    line = one_line(runner.invoke(cli, ["model", "linearize", str(LAB / "truth.toml"),
                                        "--elev", elev, "-o", str(out)]), out)
    assert "--elev" in line


# ------------------------------------------------------------------ the machine's own limits
@pytest.mark.parametrize("failure", ["zlib", "ENOSPC"])
def test_a_full_disk_while_writing_a_report_is_one_line_and_no_file(tmp_path, monkeypatch,
                                                                    failure):
    import errno
    import zlib

    from heli_id.report import pdf
    from heli_id.report.document import Document

    def full(out, plt, doc):                  # the PDF's temporary begun, then the disk is full
        raise zlib.error("Error -2 while flushing") if failure == "zlib" else \
            OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pdf, "render", full)
    target = tmp_path / "r.pdf"
    with pytest.raises(InputError, match="nothing was written"):
        pdf.write_report(Document("t", [("a", ["b"])]), target)
    assert list(tmp_path.iterdir()) == []


def test_a_refused_kernel_cache_leaves_no_build_folder(tmp_path):
    from heli_id.solvers.compiled import find_compiler

    if find_compiler() is None:
        pytest.skip("no C compiler")
    shared, tmp = tmp_path / "shared", tmp_path / "tmp"
    shared.mkdir()
    tmp.mkdir()
    shared.chmod(0o777)                            # writable by others: refused as a cache
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HELI_ID_CACHE": str(shared),
           "TMPDIR": str(tmp)}
    code = ("from heli_id.solvers import recursion; "
            "assert recursion._compiled() is not None")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "not used" in r.stderr
    assert not list(tmp.glob("heli-id-build-*"))


NAN_MODEL = '''import casadi as ca
STATES = ["y_elev"]
INPUTS = ["u1"]
OUTPUTS = ["y_elev"]
PARAMETERS = {"a": 1.0, "b": 1.0}


def ode(x, u, p):                 # NaN once u1 passes 0.4167 MU: not at the record's start
    return p["b"] * u[0] - p["a"] * x[0] + ca.log(12.5 - 30 * u[0])


def output(x, u, p):
    return x[0]
'''


def test_a_model_giving_nan_along_the_record_is_one_line(runner, tmp_path):
    model = tmp_path / "nan_model.py"
    model.write_text(NAN_MODEL)
    out = tmp_path / "g.toml"
    one_line(runner.invoke(cli, ["fit", "greybox", str(LAB / "arx_prbs.csv"), "--model",
                                 str(model), "--no-report", "-o", str(out)]), out)


def test_x0_zero_with_an_estimated_offset_is_said(runner, tmp_path):
    """A record not at rest at 0, --x0 zero: the auto offset is estimated, and said."""
    from test_tf import zoh_record

    t, u, y = zoh_record(seed=5, noise=0.01)
    f = tmp_path / "r.csv"
    f.write_text("t,u1,y_elev\n" + "".join(f"{float(a)!r},{float(b)!r},{float(c) + 0.5!r}\n"
                                           for a, b, c in zip(t, u, y)))
    res = runner.invoke(cli, ["fit", "tf", str(f), "--poles", "2", "--zeros", "1", "--x0",
                              "zero", "--no-report"])
    assert res.exit_code == 0, res.output
    assert "--x0 zero with an output offset estimated" in res.stderr
    none = runner.invoke(cli, ["fit", "tf", str(f), "--poles", "2", "--zeros", "1", "--x0",
                               "zero", "--offset", "none", "--no-report"])
    assert "output offset estimated" not in none.stderr
