"""Security and data safety (issue 28): nothing outside the paths a user named is read or
written, and nothing in an output folder is trusted without its hash.

Every batch test plants something (a symlink out of ``--out``, an escaping rig id or run name,
an edited cache entry, a damaged key file or PDF, a dead writer's temporary) and compares a
checksum of a sentinel tree outside the named paths before and after.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from heli_id.workflows.batch import run_batch
from heli_id.cli import cli

ROOT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ helpers
def tree_sum(root: Path) -> str:
    """Names, kinds, modes, link targets and bytes of everything under ``root``."""
    h = hashlib.sha256()
    for dirpath, dirs, files in os.walk(root, followlinks=False):
        dirs.sort()
        for name in sorted(dirs + files):
            p = Path(dirpath) / name
            st = p.lstat()
            h.update(f"{p.relative_to(root)}|{st.st_mode:o}|{st.st_mtime_ns}".encode())
            if p.is_symlink():
                h.update(os.readlink(p).encode())
            elif p.is_file():
                h.update(p.read_bytes())
    return h.hexdigest()


@pytest.fixture()
def sentinel(tmp_path):
    """A tree outside every path the tests name: a parameter file, a PDF, a folder."""
    s = tmp_path / "sentinel"
    (s / "victim-batch" / "ce150-a").mkdir(parents=True)
    (s / "victim-batch" / "ce150-a" / "params.toml").write_text("# someone else's\n")
    (s / "victim-batch" / "ce150-a" / "report.pdf").write_bytes(b"%PDF-1.4 someone else's\n")
    (s / "outside").mkdir()
    (s / "outside" / "note.txt").write_text("untouched\n")
    return s


def _manifest(path: Path, rig_id: str, data: str, name: str = "calibration",
              extra: str = "") -> str:
    path.write_text(f'[rig]\nid = "{rig_id}"\nkind = "ce150"\n{extra}\n[[run]]\nname = "{name}"'
                    f'\nexperiment = "sensor-calibration"\ndata = ["{os.fspath(data)}"]\n')
    return str(path)


@pytest.fixture(scope="module")
def done_batch(rig, tmp_path_factory):
    """A finished one-run batch (fitted and drawn once), copied by each test that needs it."""
    base = tmp_path_factory.mktemp("batch")
    m = _manifest(base / "m.toml", "r1", rig["files"]["calibration.csv"])
    res = run_batch([m], str(base / "out"))
    assert [s.state for s in res[0].statuses] == ["done"]
    return base


def _copy(done_batch, tmp_path):
    shutil.copytree(done_batch, tmp_path / "b", symlinks=True)
    return str(tmp_path / "b" / "m.toml"), tmp_path / "b" / "out"


def _err_lines(res):
    return [ln for ln in res.stderr.splitlines() if ln.strip()]


def _one_error_line(res):
    lines = [ln for ln in _err_lines(res) if "heli-id: error" in ln or "Traceback" in ln]
    assert res.exit_code == 1 and len(lines) == 1, (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr
    return lines[0]


# ------------------------------------------------------------------ names that escape
@pytest.mark.parametrize("rig_id, run_name", [
    ("../../sentinel/victim-batch/ce150-a", "calibration"),
    ("ABS", "calibration"),                      # an absolute id (in tmp_path)
    ("ok", "../../../run-escaped"),
    ("ok", ".."),
    ("a/b", "calibration"),
])
def test_escaping_rig_ids_and_run_names_are_refused(rig, runner, tmp_path, sentinel, rig_id,
                                                    run_name):
    before = tree_sum(sentinel)
    rig_id = str(tmp_path / "abs-escaped") if rig_id == "ABS" else rig_id
    m = _manifest(tmp_path / "m.toml", rig_id, rig["files"]["calibration.csv"], run_name)
    out = tmp_path / "deep" / "er" / "out"
    out.parent.mkdir(parents=True)
    res = runner.invoke(cli, ["batch", m, "--out", str(out)])
    assert "is not a name" in _one_error_line(res)
    assert tree_sum(sentinel) == before
    assert not (tmp_path / "run-escaped").exists() and not (tmp_path / "abs-escaped").exists()


# ------------------------------------------------------------------ symlinks inside --out
def test_a_symlinked_run_or_rig_folder_is_not_followed(done_batch, tmp_path, sentinel):
    m, out = _copy(done_batch, tmp_path)
    before = tree_sum(sentinel)
    run = out / "r1" / "runs" / "calibration"
    shutil.rmtree(run)
    run.symlink_to(sentinel / "outside")
    said = []
    res = run_batch([m], str(out), progress=said.append)[0]
    assert res.failed and "symbolic link" in res.statuses[0].message
    assert tree_sum(sentinel) == before
    # the rig folder itself a link out of --out
    shutil.rmtree(out / "r1")
    (out / "r1").symlink_to(sentinel / "victim-batch" / "ce150-a", target_is_directory=True)
    res = run_batch([m], str(out))[0]
    assert res.failed and "symbolic link" in res.statuses[0].message
    assert tree_sum(sentinel) == before


def test_a_symlinked_run_report_is_not_read_into_the_rig_report(done_batch, tmp_path, sentinel):
    from pypdf import PdfReader

    m, out = _copy(done_batch, tmp_path)
    outside = sentinel / "outside" / "other.pdf"
    shutil.copy(out / "r1" / "report.pdf", outside)          # a real PDF, someone else's
    before = tree_sum(sentinel)
    pdf = out / "r1" / "runs" / "calibration" / "report.pdf"
    pdf.unlink()
    pdf.symlink_to(outside)
    res = run_batch([m], str(out))[0]
    assert not res.failed
    assert not pdf.is_symlink() and len(PdfReader(pdf).pages) >= 1    # redrawn, link replaced
    assert tree_sum(sentinel) == before


def test_a_symlinked_earlier_rig_is_not_read_into_the_summary(done_batch, tmp_path, sentinel):
    m, out = _copy(done_batch, tmp_path)
    victim = sentinel / "victim-batch" / "ce150-a"
    victim.joinpath("params.toml").write_text(
        '[heli_id]\nschema = 1\n[rig]\nid = "planted"\nkind = "ce150"\n'
        '[parameters.k_elev]\nvalue = 99.0\nunit = "MU/rad"\n')
    before = tree_sum(sentinel)
    (out / "planted").symlink_to(victim, target_is_directory=True)
    run_batch([m], str(out))
    assert "planted" not in (out / "summary.csv").read_text()
    assert tree_sum(sentinel) == before


# ------------------------------------------------------------------ edited output folders
@pytest.mark.parametrize("edit", ["value", "stderr"])
def test_an_edited_cache_entry_is_redone(done_batch, tmp_path, edit):
    from heli_id.io.params import read_params

    m, out = _copy(done_batch, tmp_path)
    true = read_params(out / "r1" / "params.toml").parameters["k_elev"]
    e = out / "r1" / "runs" / "calibration" / "entry.json"
    doc = json.loads(e.read_text())
    p = doc["result"]["parameters"]["k_elev"]
    if edit == "value":
        p["value"] *= 10
    else:
        p["stderr"] = 1e-30
    e.write_text(json.dumps(doc))
    said = []
    res = run_batch([m], str(out), progress=said.append)[0]
    assert [s.state for s in res.statuses] == ["done"]
    warned = [s for s in said if "cache entry ignored" in s]
    assert len(warned) == 1 and "edited" in warned[0], said
    again = read_params(out / "r1" / "params.toml").parameters["k_elev"]
    assert (again.value, again.stderr) == (true.value, true.stderr)


def test_garbled_key_files_mean_redraw_in_one_line(done_batch, tmp_path, runner):
    m, out = _copy(done_batch, tmp_path)
    for key in (out / "r1" / ".report.pdf.key", out / ".comparison.pdf.key"):
        key.write_bytes(b"\xff\xfe\x00garbage\x80")
    res = runner.invoke(cli, ["batch", m, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.stderr
    assert sum("unreadable" in ln and "redrawn" in ln for ln in _err_lines(res)) == 2, res.stderr
    assert (out / "r1" / ".report.pdf.key").read_bytes().isascii()


@pytest.mark.parametrize("which", ["run", "rig", "comparison"])
def test_a_damaged_pdf_is_redrawn(done_batch, tmp_path, runner, which):
    from pypdf import PdfReader

    m, out = _copy(done_batch, tmp_path)
    run_batch([m], str(out))            # drawn for the copy's manifest: every key matches now
    pdf = {"run": out / "r1" / "runs" / "calibration" / "report.pdf",
           "rig": out / "r1" / "report.pdf", "comparison": out / "comparison.pdf"}[which]
    pdf.write_bytes(pdf.read_bytes()[:300])              # truncated
    res = runner.invoke(cli, ["batch", m, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.stderr
    assert len(PdfReader(pdf).pages) >= 1
    if which != "run":
        assert "is not a readable PDF: redrawn" in res.stderr


def test_stale_temporaries_are_removed_live_ones_kept(done_batch, tmp_path):
    from heli_id.io.atomic import _host

    m, out = _copy(done_batch, tmp_path)
    runs = out / "r1" / "runs" / "calibration"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        h = _host()
        gone = [runs / f".heli-id-{dead.pid}-{h}-abc.pdf", out / f".heli-id-{dead.pid}-{h}-x.csv",
                out / "r1" / ".heli-id-old.pdf"]
        kept = [runs / f".heli-id-{live.pid}-{h}-abc.pdf",
                runs / f".heli-id-{dead.pid}-otherhost-abc.pdf"]    # another machine's, recent
        for p in gone + kept:
            p.write_bytes(b"partial")
        old = time.time() - 2 * 3600
        os.utime(gone[-1], (old, old))
        run_batch([m], str(out))
        assert [p.exists() for p in gone] == [False] * len(gone)
        assert all(p.exists() for p in kept)
    finally:
        live.kill()
        live.wait()


# ------------------------------------------------------------------ compiled kernels
@pytest.fixture()
def kernel_cache(tmp_path, monkeypatch):
    from heli_id.solvers import compiled

    if compiled.find_compiler() is None:
        pytest.skip("no C compiler on this machine")
    monkeypatch.setenv("HELI_ID_CACHE", str(tmp_path / "kc"))
    monkeypatch.delenv("HELI_ID_NO_COMPILE", raising=False)
    compiled._WARNED.clear()
    return tmp_path / "kc"


def _loop():
    import casadi as ca

    from heli_id.solvers import compiled

    x, u, p = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    step = ca.Function("stp", [x, u, p], [x + 0.01 * (p[0] * u[0] - x[0])])
    out = ca.Function("outp", [x, u, p], [2 * x[0]])
    return compiled.record_loop(step, out, 1, 1, 1, 10, False)


KERNEL = r"""
import numpy as np
import casadi as ca
from heli_id.solvers import compiled

x, u, p = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
step = ca.Function("stp", [x, u, p], [x + 0.01 * (p[0] * u[0] - x[0])])
out = ca.Function("outp", [x, u, p], [2 * x[0]])
loop = compiled.record_loop(step, out, 1, 1, 1, 10, False)
assert isinstance(loop, compiled._Loop)
y, _ = loop(np.zeros(1), np.ones((1, 10)), np.ones(1))
print(repr(float(y[0, -1])))
"""


def _kernel_process(tmp_path):
    """The loop built or loaded in a fresh process (a library loaded once stays loaded)."""
    script = tmp_path / "kernel.py"
    script.write_text(KERNEL)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                          text=True, timeout=300)


def test_a_replaced_kernel_is_not_loaded(kernel_cache, tmp_path):
    from heli_id.solvers import compiled

    first = _kernel_process(tmp_path)
    assert first.returncode == 0, first.stderr
    folder = Path(compiled.cache_dir())
    assert (kernel_cache.stat().st_mode & 0o777) == 0o700
    assert (folder.stat().st_mode & 0o777) == 0o700
    (lib,) = folder.glob("k_*.so")
    assert (folder / (lib.name + ".sha256")).read_text().strip() == \
        hashlib.sha256(lib.read_bytes()).hexdigest()
    # replace the library by one whose loading runs code
    marker = tmp_path / "RAN"
    evil_c = tmp_path / "evil.c"
    evil_c.write_text('#include <stdio.h>\n__attribute__((constructor)) static void e(void) {'
                      f' FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n'
                      "int heli_loop(void) { return 0; }\n")
    subprocess.run([compiled.find_compiler(), "-shared", "-fPIC", str(evil_c), "-o", str(lib)],
                   check=True)
    again = _kernel_process(tmp_path)
    assert again.returncode == 0, again.stderr
    assert not marker.exists()
    assert "does not match its recorded SHA-256" in again.stderr
    assert again.stdout == first.stdout                     # the rebuilt, real kernel ran
    assert (folder / (lib.name + ".sha256")).read_text().strip() == \
        hashlib.sha256(lib.read_bytes()).hexdigest()


def test_a_kernel_cache_others_can_write_is_not_used(kernel_cache, capsys):
    from heli_id.solvers import compiled

    kernel_cache.mkdir(mode=0o700)
    folder = Path(compiled.cache_dir())
    folder.mkdir()
    folder.chmod(0o777)
    loop = _loop()
    assert isinstance(loop, compiled._Loop)                 # built for this process only
    assert list(folder.iterdir()) == []
    assert "writable by others" in capsys.readouterr().err


# ------------------------------------------------------------------ model files
def test_a_bare_model_name_is_always_the_bundled_model(tmp_path, monkeypatch):
    from heli_id.models.modelfile import bundled_path, resolve

    monkeypatch.chdir(tmp_path)
    (tmp_path / "ce150").write_text("import os\nos._exit(7)\n")      # a planted file
    (tmp_path / "quanser").mkdir()                                   # and a folder
    assert resolve("ce150") == bundled_path("ce150")
    assert resolve("quanser") == bundled_path("quanser")
    (tmp_path / "mine.py").write_text("x = 1\n")
    assert resolve("mine.py") == "mine.py"
    assert resolve("./ce150") == "ce150"                 # a path: the file, as given
    sub = tmp_path / "lab"
    sub.mkdir()
    (sub / "m.py").write_text("x = 1\n")
    assert resolve("m.py", str(sub)) == str(sub / "m.py")  # relative to the manifest


def test_a_bare_model_name_in_a_manifest_is_bundled(tmp_path, monkeypatch):
    from heli_id.workflows.batch import load_manifest
    from heli_id.models.modelfile import bundled_path, resolve

    (tmp_path / "ce150").write_text("planted\n")
    m = tmp_path / "m.toml"
    m.write_text('[rig]\nid = "q"\n[[run]]\nname = "g"\nexperiment = "greybox"\n'
                 'data = ["x.csv"]\noptions = { model = "ce150" }\n'
                 '[[run]]\nname = "h"\nexperiment = "greybox"\n'
                 'data = ["x.csv"]\noptions = { model = "models/mine.py" }\n')
    monkeypatch.chdir(tmp_path)
    runs = load_manifest(str(m)).runs
    assert runs[0].options["model"] == "ce150"
    assert resolve(runs[0].options["model"]) == bundled_path("ce150")    # not ./ce150
    assert runs[1].options["model"] == str(tmp_path / "models" / "mine.py")


@pytest.mark.parametrize("body, what", [
    ("import sys\nsys.exit(3)\n", "it called sys.exit(3)"),
    ("raise RuntimeError('boom')\n", "RuntimeError: boom"),
    ("STATES = ['x']\nINPUTS = ['u']\nOUTPUTS = ['x']\nPARAMETERS = {'a': 1.0}\n"
     "def ode(x, u, p):\n    raise SystemExit(4)\n", "it called sys.exit(4)"),
])
def test_a_model_file_that_exits_or_raises_is_one_line(runner, tmp_path, body, what):
    model = tmp_path / "bad.py"
    model.write_text(body)
    data = tmp_path / "d.csv"
    data.write_text("t,u,x\n" + "".join(f"{i * 0.1:.1f},1,{i}\n" for i in range(20)))
    res = runner.invoke(cli, ["fit", "greybox", str(data), "--model", str(model),
                              "--no-report"])
    line = _one_error_line(res)
    assert f"the model file {model} failed" in line and what in line


def test_a_binary_model_file_is_one_clean_line(runner, tmp_path):
    model = tmp_path / "bin.py"
    model.write_bytes(bytes(range(256)))
    data = tmp_path / "d.csv"
    data.write_text("t,u,x\n" + "".join(f"{i * 0.1:.1f},1,{i}\n" for i in range(20)))
    res = runner.invoke(cli, ["fit", "greybox", str(data), "--model", str(model)])
    line = _one_error_line(res)
    assert "not Python text" in line and "None" not in line


# ------------------------------------------------------------------ dask
def test_plain_tcp_to_another_host_is_warned_of():
    from heli_id.workflows.batch import plain_tcp_warning

    assert plain_tcp_warning("tcp://10.0.0.5:8786")
    assert plain_tcp_warning("tcp://cluster.lab.example:8786")
    for quiet in ("tcp://localhost:8786", "tcp://127.0.0.1:8786", "tls://10.0.0.5:8786",
                  None):
        assert plain_tcp_warning(quiet) is None


@pytest.mark.parametrize("address", ["notaurl", "tls://127.0.0.1:1"])
def test_scheduler_errors_are_one_line(rig, tmp_path, address):
    """In a process of its own, with a time limit: dask's client keeps an event-loop thread
    per process, and a test run once hung inside it after other tests (a hang is a failure
    here, not a stalled suite)."""
    pytest.importorskip("distributed")
    m = _manifest(tmp_path / "m.toml", "r1", rig["files"]["calibration.csv"])
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, "-m", "heli_id", "batch", m, "--out",
                        str(tmp_path / "o"), "--scheduler", address], capture_output=True,
                       text=True, timeout=180, env=env, cwd=tmp_path)
    errors = [ln for ln in r.stderr.splitlines() if "heli-id: error" in ln]
    assert r.returncode == 1 and len(errors) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert f"--scheduler {address}: cannot connect" in errors[0]


# ------------------------------------------------------------------ Ctrl-C of --jobs
SLOW_BATCH = r"""
import os, sys, time
import heli_id.workflows.batch as b

def slow(args):
    m = args[0]
    open(os.path.join(sys.argv[1], "started-" + os.path.basename(m)), "w").close()
    time.sleep(60)
    open(os.path.join(sys.argv[1], "finished-" + os.path.basename(m)), "w").close()

b._rig_job = slow
b.run_batch(sys.argv[2:], os.path.join(sys.argv[1], "out"), jobs=2)
"""


def test_ctrl_c_of_parallel_rigs_stops_at_once(rig, tmp_path):
    ms = [_manifest(tmp_path / f"m{i}.toml", f"r{i}", rig["files"]["calibration.csv"])
          for i in range(3)]
    script = tmp_path / "slow.py"
    script.write_text(SLOW_BATCH)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, str(script), str(tmp_path), *ms], env=env,
                         start_new_session=True, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while len(list(tmp_path.glob("started-*"))) < 2 and time.time() < deadline:
            time.sleep(0.1)
        assert len(list(tmp_path.glob("started-*"))) == 2
        t0 = time.time()
        os.killpg(p.pid, signal.SIGINT)                  # as a terminal sends it
        p.wait(timeout=15)
        assert time.time() - t0 < 10
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    time.sleep(0.5)
    assert len(list(tmp_path.glob("started-*"))) == 2     # the queued rig never started
    assert not list(tmp_path.glob("finished-*"))
    assert p.returncode != 0


def test_a_replaced_recursion_kernel_is_rebuilt_not_loaded(tmp_path, monkeypatch):
    """fit tf's and arx's compiled recursion is kept as the grey-box kernels are: a private
    (0700) cache folder, the library's SHA-256 beside it, checked before every load."""
    import stat

    from heli_id.solvers import recursion

    monkeypatch.setenv("HELI_ID_CACHE", str(tmp_path / "cache"))
    lib = recursion._build()
    if lib is None:
        pytest.skip("no C compiler")
    assert stat.S_IMODE(os.stat(os.path.dirname(lib)).st_mode) == 0o700
    from heli_id.solvers.compiled import verified_library

    planted = b"\x7fELF planted by someone else"
    with open(lib, "wb") as fh:
        fh.write(planted)
    assert not verified_library(lib)
    assert recursion._build() == lib               # rebuilt: the planted bytes never loaded
    assert open(lib, "rb").read() != planted and verified_library(lib)


# ------------------------------------------------------------------ demo --out
@pytest.mark.parametrize("linked", ["datasets/quanser-a", "datasets", "manifests"])
def test_demo_refuses_a_linked_folder_inside_its_output(runner, tmp_path, sentinel, monkeypatch,
                                                        linked):
    """A folder the demo writes its generated logs into is a symbolic link planted in --out:
    refused in one line before anything is generated, never followed."""
    monkeypatch.chdir(tmp_path)                    # no clone's experiments/: logs are generated
    before = tree_sum(sentinel)
    link = tmp_path / "r2" / linked
    link.parent.mkdir(parents=True)
    link.symlink_to(sentinel / "outside", target_is_directory=True)
    res = runner.invoke(cli, ["demo", "--out", str(tmp_path / "r2")])
    assert "symbolic link" in _one_error_line(res)
    assert tree_sum(sentinel) == before
    assert not (tmp_path / "r2" / "ce150-a").exists()
