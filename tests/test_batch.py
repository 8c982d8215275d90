"""Batch: dependency ordering, failure isolation, reuse and --force, the dask path, drift."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import pytest

from heli_id.workflows.batch import load_manifest, order_runs, run_batch
from heli_id.cli import cli

from conftest import within

ROOT = Path(__file__).resolve().parent.parent


def _manifest(path: Path, rig_id: str, files: dict, runs: list[tuple[str, str, str, dict]]):
    lines = [f'[rig]\nid = "{rig_id}"\nkind = "ce150"\n']
    for name, exp, key, opts in runs:
        rel = os.path.relpath(files[key], path.parent)
        lines.append(f'[[run]]\nname = "{name}"\nexperiment = "{exp}"\ndata = ["{rel}"]')
        if opts:
            lines.append("options = { " + ", ".join(f'{k} = "{v}"' for k, v in opts.items()) + " }")
        lines.append("")
    path.write_text("\n".join(lines))
    return str(path)


STATIC = [  # deliberately in the wrong order
    ("motor", "motor-static", "motor_static.csv", {}),
    ("gravity", "gravity-torque", "gravity_torque.csv", {}),
    ("calibration", "sensor-calibration", "calibration.csv", {}),
]


def test_runs_are_ordered_by_dependencies(rig, tmp_path):
    m = _manifest(tmp_path / "m.toml", "r1", rig["files"], STATIC)
    order, deps = order_runs(load_manifest(m))
    assert [r.name for r in order] == ["calibration", "gravity", "motor"]
    assert deps["motor"] == {"gravity", "calibration"}


def test_broken_run_is_isolated_and_reuse_and_force(rig, tmp_path, runner):
    files = dict(rig["files"])
    bad = tmp_path / "bad_gravity.csv"
    bad.write_text("delta_m,l0,y_elev\n0.01,0.1,abc\n")
    files["bad"] = str(bad)
    m = _manifest(tmp_path / "m.toml", "r2", files,
                  [("calibration", "sensor-calibration", "calibration.csv", {}),
                   ("gravity", "gravity-torque", "bad", {}),
                   ("motor", "motor-static", "motor_static.csv", {}),
                   ("gravity_azim", "gravity-torque", "gravity_torque_azim.csv", {"axis": "azim"})])
    out = tmp_path / "out"
    res = runner.invoke(cli, ["batch", m, "--out", str(out)])
    assert res.exit_code == 1
    assert "failed: gravity" in res.stdout and "skipped: motor" in res.stdout
    params = (out / "r2" / "params.toml").read_text()
    assert "k_elev" in params and "tau_gext" in params and "[parameters.a1]" not in params
    assert (out / "summary.csv").exists() and (out / "comparison.pdf").exists()
    # fix the file: the calibration and the azimuth run are reused, the rest is done
    shutil.copy(rig["files"]["gravity_torque.csv"], bad)
    res = runner.invoke(cli, ["batch", m, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "4/4 runs ok (2 reused)" in res.stdout
    pdfs = [out / "r2" / "report.pdf", out / "comparison.pdf"]

    def written():            # each write is a new file renamed into place
        return [(p.stat().st_ino, p.stat().st_mtime_ns) for p in pdfs]
    before = written()
    res = runner.invoke(cli, ["batch", m, "--out", str(out)])
    assert "4/4 runs ok (4 reused)" in res.stdout
    # nothing changed: neither the rig report nor the comparison is drawn again
    assert written() == before
    assert "report.pdf unchanged: not redrawn" in res.stderr
    res = runner.invoke(cli, ["batch", m, "--out", str(out), "--force"])
    assert "4/4 runs ok (0 reused)" in res.stdout
    assert all(a != b for a, b in zip(written(), before))


def test_dask_local_cluster(rig, tmp_path):
    distributed = pytest.importorskip("distributed")
    m1 = _manifest(tmp_path / "a.toml", "ra", rig["files"], STATIC[1:])
    m2 = _manifest(tmp_path / "b.toml", "rb", rig["files"], STATIC[1:])
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        results = run_batch([m1, m2], str(tmp_path / "out"), scheduler=cluster.scheduler_address)
    assert sorted(r.rig_id for r in results) == ["ra", "rb"]
    for r in results:
        assert not r.failed
        p = r.parameters["tau_g"]
        assert within(p["value"], rig["truth"]["tau_g"], p["stderr"], k=4, rel=0.01)
    rows = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))
    assert {r["rig"] for r in rows} == {"ra", "rb"}


def test_drift_is_flagged_on_a_changed_rig(tmp_path):
    from heli_id.virtual import ce150 as v
    from heli_id.io.csv import write_csv
    import numpy as np

    truth = v.draw_truth(5)
    files = {}
    for sem, scale in (("old", 1.0), ("new", 1.15)):      # the gravity torque moved by 15 %
        d = tmp_path / sem
        d.mkdir()
        rng = np.random.default_rng(1)
        write_csv(d / "calibration.csv", v.calibration(truth, rng))
        t2 = dict(truth, tau_g=truth["tau_g"] * scale)
        write_csv(d / "gravity_torque.csv", v.gravity_trials(t2, np.random.default_rng(2), "elev"),
                  {"alpha0": np.pi / 2})
        files[sem] = {"calibration.csv": str(d / "calibration.csv"),
                      "gravity_torque.csv": str(d / "gravity_torque.csv")}
    runs = [("calibration", "sensor-calibration", "calibration.csv", {}),
            ("gravity", "gravity-torque", "gravity_torque.csv", {})]
    run_batch([_manifest(tmp_path / "old.toml", "lab-1", files["old"], runs)],
                    str(tmp_path / "semester1"))
    new = run_batch([_manifest(tmp_path / "new.toml", "lab-1", files["new"], runs)],
                    str(tmp_path / "semester2"), baseline=str(tmp_path / "semester1"))
    drift = {d["parameter"]: d for d in new[0].drift}
    assert drift["tau_g"]["drifted"] and not drift["k_elev"]["drifted"]
    rows = {r["parameter"]: r for r in csv.DictReader(open(tmp_path / "semester2" / "summary.csv"))}
    assert rows["tau_g"]["drifted"] == "true" and rows["k_elev"]["drifted"] == "false"


def test_bundled_lab_batch_from_the_manifests(demo, tmp_path, runner):
    """Every bundled manifest with --jobs 2, into a copy of the demo's folder: the demo has
    identified its rigs from the same manifests (the same batch runner), so their runs are
    reused from the copied cache and the others are identified here."""
    assert demo[0].exit_code == 0, demo[0].output
    manifests = sorted(str(p) for p in (ROOT / "experiments").glob("*.toml"))
    assert len(manifests) >= 2
    out = tmp_path / "out"
    shutil.copytree(demo[1], out)
    identified = {p.name for p in out.iterdir() if (p / "params.toml").exists()}
    res = runner.invoke(cli, ["batch", *manifests, "--out", str(out), "--jobs", "2"])
    assert res.exit_code == 0, res.output
    assert identified and len(identified) < len(manifests)     # some rigs done here afresh
    for m in manifests:
        rid = load_manifest(m).rig_id
        assert (out / rid / "params.toml").exists() and (out / rid / "report.pdf").exists()
        n = len(load_manifest(m).runs)
        reused = n if rid in identified else 0
        assert f"{rid}: {n}/{n} runs ok ({reused} reused)" in res.stdout, res.stdout


@pytest.mark.parametrize("setup, message", [
    (lambda d: d / "missing.toml", "no such manifest"),
    (lambda d: d, "cannot read manifest"),
    (lambda d: (d / "bad.toml").write_text("[rig\n") and d / "bad.toml", "not a valid TOML manifest"),
    (lambda d: (d / "norig.toml").write_text("[[run]]\n") and d / "norig.toml", r"needs \[rig\]"),
])
def test_bad_manifests_are_refused_in_one_line(tmp_path, setup, message):
    from heli_id.errors import InputError

    with pytest.raises(InputError, match=message):
        load_manifest(str(setup(tmp_path)))


_RUN = '[[run]]\nname = "c"\nexperiment = "sensor-calibration"\ndata = ["c.csv"]\n'


@pytest.mark.parametrize("text, message", [
    ('extra = 3\n[rig]\nid = "r"\nkind = "ce150"\n' + _RUN,
     r"the top level: unknown key 'extra' \(known keys: rig, run\)"),
    ('[rig]\nid = "r"\nkind = "ce150"\nlab = 2\n' + _RUN, r"\[rig\] unknown key 'lab'"),
    ('[rig]\nid = "r"\nkind = "ce150"\n' + _RUN + _RUN.replace('"c"', '"d"') + "bogus_key = 1\n",
     r"run 2: \[\[run\]\] unknown key 'bogus_key' \(known keys: name, experiment, data"),
    ('[rig]\nid = "r"\nkind = "boeing"\n' + _RUN,
     r"\[rig\] kind = 'boeing' is not a rig kind \(kinds: ce150, quanser, twin-rotor\)"),
])
def test_unknown_manifest_keys_and_kinds_are_refused_at_load(tmp_path, text, message):
    from heli_id.errors import InputError

    (tmp_path / "m.toml").write_text(text)
    with pytest.raises(InputError, match=f"m.toml: {message}"):
        load_manifest(str(tmp_path / "m.toml"))


def test_a_rig_of_another_kind_is_batched_with_the_general_methods(tmp_path):
    """A lab's rig heli-id has no model of (kind = "heli2dof", or the "unknown" a model fit
    writes) is batched with the general methods; a rig's own experiment on it is refused."""
    from heli_id.errors import InputError

    arx = '[[run]]\nname = "a"\nexperiment = "arx"\ndata = ["a.csv"]\n'
    for kind in ("heli2dof", "unknown"):
        (tmp_path / "m.toml").write_text(f'[rig]\nid = "r"\nkind = "{kind}"\n' + arx)
        assert [r.experiment for r in load_manifest(str(tmp_path / "m.toml")).runs] == ["arx"]
    (tmp_path / "m.toml").write_text('[rig]\nid = "r"\nkind = "heli2dof"\n' + arx + _RUN)
    with pytest.raises(InputError, match="sensor-calibration is an experiment of"):
        load_manifest(str(tmp_path / "m.toml"))


@pytest.mark.parametrize("written", ["summary.csv", "comparison.pdf", "r1/params.toml",
                                     "r1/runs/c/calibration.csv"])
def test_an_output_naming_a_run_input_is_refused_before_writing(rig, tmp_path, runner, written):
    """A run reading a file the batch writes (summary.csv, comparison.pdf, anything in the
    rig's folder) would have it replaced: refused in one line, the file untouched, nothing
    written."""
    out = tmp_path / "out"
    log = out / written
    log.parent.mkdir(parents=True)
    shutil.copy(rig["files"]["calibration.csv"], log)
    before = log.read_bytes()
    m = tmp_path / "m.toml"
    m.write_text(f'[rig]\nid = "r1"\nkind = "ce150"\n[[run]]\nname = "c"\n'
                 f'experiment = "sensor-calibration"\ndata = ["out/{written}"]\n')
    res = runner.invoke(cli, ["batch", str(m), "--out", str(out)])
    assert res.exit_code == 1 and "Traceback" not in res.stderr
    assert f"run c: data {log} is a file this batch writes" in res.stderr
    assert log.read_bytes() == before
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == \
        [written]



def test_a_log_beside_the_batchs_files_in_a_rig_folder_is_read(rig, tmp_path):
    """Only the files the batch writes are refused as inputs: another log in the rig's folder
    is read (and kept)."""
    out = tmp_path / "out"
    (out / "r1").mkdir(parents=True)
    shutil.copy(rig["files"]["calibration.csv"], out / "r1" / "calibration.csv")
    m = tmp_path / "m.toml"
    m.write_text('[rig]\nid = "r1"\nkind = "ce150"\n[[run]]\nname = "c"\n'
                 'experiment = "sensor-calibration"\ndata = ["out/r1/calibration.csv"]\n')
    assert [s.state for s in run_batch([str(m)], str(out))[0].statuses] == ["done"]
    assert (out / "r1" / "calibration.csv").read_bytes() == \
        open(rig["files"]["calibration.csv"], "rb").read()


def test_a_bad_option_fails_its_run_alone_named_by_rig_and_run(rig, tmp_path, runner):
    """An unknown option or a bad value fails that run (named), the runs not depending on it
    still run, those depending on it are skipped; a cycle and a broken baseline file name the
    rig (and the cycle its runs)."""
    m = _manifest(tmp_path / "m.toml", "r-opt", rig["files"],
                  [("calibration", "sensor-calibration", "calibration.csv", {}),
                   ("gravity", "gravity-torque", "gravity_torque.csv", {"axs": "elev"}),
                   ("motor", "motor-static", "motor_static.csv", {}),
                   ("azim", "gravity-torque", "gravity_torque_azim.csv", {"axis": "diagonal"})])
    res = runner.invoke(cli, ["batch", m, "--out", str(tmp_path / "out")])
    assert res.exit_code == 1 and "Traceback" not in res.stderr
    assert "r-opt: 1/4 runs ok" in res.stdout
    assert "failed: gravity (gravity-torque): gravity-torque: unknown option 'axs'" in res.stdout
    assert "skipped: motor (motor-static): depends on failed run" in res.stdout
    assert "failed: azim (gravity-torque): gravity-torque: option 'axis' is 'diagonal'" \
        in res.stdout
    assert "manifest (-)" not in res.stdout
    # the rig as a whole: named, and said to be the whole rig
    (tmp_path / "out" / "r-opt" / "runs").rename(tmp_path / "elsewhere")
    (tmp_path / "out" / "r-opt" / "runs").symlink_to(tmp_path / "elsewhere")
    res = runner.invoke(cli, ["batch", m, "--out", str(tmp_path / "out")])
    assert "failed: rig r-opt (every run): " in res.stdout and "symbolic link" in res.stdout
    # a broken baseline file: refused before any run, naming the rig
    (tmp_path / "base" / "r-opt").mkdir(parents=True)
    (tmp_path / "base" / "r-opt" / "params.toml").write_text("garbage [[\n")
    res = runner.invoke(cli, ["batch", m, "--out", str(tmp_path / "out2"), "--baseline",
                              str(tmp_path / "base")])
    assert res.exit_code == 1 and "Traceback" not in res.stderr
    assert f"--baseline {tmp_path / 'base'}: rig r-opt: " in res.stderr
    assert "no run was run" in res.stderr and not (tmp_path / "out2").exists()


def test_no_params_file_for_a_rig_without_a_successful_run(rig, tmp_path, runner):
    """A rig whose every run failed gets no params.toml (nothing could read it back), said on
    its line; an earlier one the batch wrote is removed, a foreign one is left as it was."""
    bad = tmp_path / "bad.csv"
    bad.write_text("y_elev,elev\n0.1,abc\n")
    good = _manifest(tmp_path / "m.toml", "r-none", rig["files"],
                     [("calibration", "sensor-calibration", "calibration.csv", {})])
    out = tmp_path / "out"
    assert runner.invoke(cli, ["batch", good, "--out", str(out)]).exit_code == 0
    params = out / "r-none" / "params.toml"
    assert params.exists()
    shutil.rmtree(out / "r-none" / "runs")                    # no last good result to keep
    failing = _manifest(tmp_path / "m.toml", "r-none", dict(rig["files"], bad=str(bad)),
                        [("calibration", "sensor-calibration", "bad", {})])
    res = runner.invoke(cli, ["batch", failing, "--out", str(out)])
    assert res.exit_code == 1 and "Traceback" not in res.stderr
    assert "r-none: 0/1 runs ok (0 reused), no run succeeded: no params.toml written" \
        in res.stdout
    assert not params.exists() and not (out / "r-none" / ".params.toml.key").exists()
    assert (out / "r-none" / "report.pdf").exists()   # the first batch's report: kept, said
    assert "report.pdf is an earlier batch's: left as it was" in res.stdout + res.stderr
    assert "comparison.pdf not drawn" in res.stderr and "comparison.pdf" not in res.stdout
    foreign = '[heli_id]\nschema = 1\n[rig]\nid = "r-none"\n# someone else\'s\n'
    params.write_text(foreign)
    said = []
    run_batch([failing], str(out), progress=said.append)
    assert params.read_text() == foreign
    assert any("not the batch's own" in s for s in said), said


def test_a_cycle_names_the_rig_and_its_runs(tmp_path):
    from heli_id.errors import InputError

    m = tmp_path / "m.toml"
    m.write_text('[rig]\nid = "r-cyc"\nkind = "ce150"\n'
                 '[[run]]\nname = "gravity"\nexperiment = "gravity-torque"\ndata = ["g.csv"]\n'
                 '[[run]]\nname = "grey"\nexperiment = "greybox"\ndata = ["c.csv"]\n'
                 'options = { model = "ce150" }\n')
    with pytest.raises(InputError, match=r"m.toml: rig r-cyc: the runs depend on each other in "
                                         r"a cycle \(.*grey.*\): no run of the rig was run"):
        order_runs(load_manifest(str(m)))


def test_a_drift_beyond_any_scale_prints_three_digits():
    from heli_id.workflows.batch import sigma_text

    assert sigma_text(3.3734070804231533e153) == "3.37e+153 sigma"
    assert sigma_text(4.04) == "4.04 sigma"


# ------------------------------------------------ option files, version, cache, output folder
def _arx_manifest(tmp_path, rig, validation: str):
    files = dict(rig["files"], validation=validation)
    m = _manifest(tmp_path / "arx.toml", "ce150-test", files,
                  [("arx", "arx", "arx_prbs.csv", {"decimate": 5, "na": "2", "nb": "2"})])
    text = open(m).read().replace('decimate = "5"', 'decimate = 5')
    rel = os.path.relpath(validation, tmp_path)
    text = text.replace('options = { ', f'options = {{ validate = "{rel}", ')
    Path(m).write_text(text)
    return m


def test_files_named_by_options_go_through_the_runner(rig, tmp_path):
    """arx's validation file is hashed into the provenance and the reuse key: a changed
    validation file redoes the run."""
    val = tmp_path / "validation.csv"
    shutil.copy(rig["files"]["arx_prbs_validation.csv"], val)
    m = _arx_manifest(tmp_path, rig, str(val))
    out = tmp_path / "out"
    r1 = run_batch([m], str(out))[0]
    assert [s.state for s in r1.statuses] == ["done"]
    entry = json.load(open(out / "ce150-test" / "runs" / "arx" / "entry.json"))
    roles = {i.get("role"): i for i in entry["provenance"]["inputs"]}
    assert roles["validate"]["path"] == str(val) and len(roles["validate"]["sha256"]) == 64
    assert [s.state for s in run_batch([m], str(out))[0].statuses] == ["reused"]
    shutil.copy(rig["files"]["arx_prbs.csv"], val)             # another validation record
    assert [s.state for s in run_batch([m], str(out))[0].statuses] == ["done"]


def test_the_cache_is_data_only_and_damaged_entries_are_redone(rig, tmp_path):
    import pickle

    m = _manifest(tmp_path / "m.toml", "r5", rig["files"],
                  [("calibration", "sensor-calibration", "calibration.csv", {})])
    out = tmp_path / "out"
    assert [s.state for s in run_batch([m], str(out))[0].statuses] == ["done"]
    assert [s.state for s in run_batch([m], str(out))[0].statuses] == ["reused"]
    runs = out / "r5" / "runs"
    marker = tmp_path / "MARKER"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))
    # a planted pickle beside the entry, and one in place of the arrays
    (runs / "calibration.pkl").write_bytes(pickle.dumps({"key": "x", "outcome": Evil()}))
    (runs / "calibration" / "arrays.npz").write_bytes(pickle.dumps(Evil()))
    said = []
    r = run_batch([m], str(out), progress=said.append)[0]
    assert not marker.exists()
    assert [s.state for s in r.statuses] == ["done"]
    assert any("cache entry ignored" in s and "SHA-256" in s for s in said), said
    # malformed JSON: ignored, redone; then reused again
    (runs / "calibration" / "entry.json").write_text("{not json")
    said = []
    assert [s.state for s in run_batch([m], str(out), progress=said.append)[0].statuses] \
        == ["done"]
    assert any("unreadable" in s for s in said)
    assert [s.state for s in run_batch([m], str(out))[0].statuses] == ["reused"]
    # an entry written by another version of heli-id is not reused
    e = runs / "calibration" / "entry.json"
    doc = json.load(open(e))
    doc["version"] = "0.0.1"
    e.write_text(json.dumps(doc))
    said = []
    assert [s.state for s in run_batch([m], str(out), progress=said.append)[0].statuses] \
        == ["done"]
    assert any("written by heli-id 0.0.1" in s for s in said)
    assert not marker.exists()


def test_summary_keeps_the_rigs_of_earlier_batches(rig, tmp_path):
    runs = [("calibration", "sensor-calibration", "calibration.csv", {})]
    out = tmp_path / "out"
    run_batch([_manifest(tmp_path / "a.toml", "lab-a", rig["files"], runs)], str(out))
    said = []
    run_batch([_manifest(tmp_path / "b.toml", "lab-b", rig["files"], runs)], str(out),
              progress=said.append)
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert {r["rig"] for r in rows} == {"lab-a", "lab-b"}
    assert any("earlier batches" in s and "lab-a" in s for s in said)


def test_baseline_must_be_an_earlier_batch_folder(rig, tmp_path):
    from heli_id.errors import InputError

    runs = [("calibration", "sensor-calibration", "calibration.csv", {})]
    m = _manifest(tmp_path / "a.toml", "lab-a", rig["files"], runs)
    run_batch([m], str(tmp_path / "s1"))
    with pytest.raises(InputError, match="no such baseline folder"):
        run_batch([m], str(tmp_path / "s2"), baseline=str(tmp_path / "nowhere"))
    with pytest.raises(InputError, match="this is one rig's folder"):
        run_batch([m], str(tmp_path / "s2"), baseline=str(tmp_path / "s1" / "lab-a"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no rig's params.toml"):
        run_batch([m], str(tmp_path / "s2"), baseline=str(tmp_path / "empty"))
    # unchanged values without a standard error are not drift
    new = run_batch([m], str(tmp_path / "s2"), baseline=str(tmp_path / "s1"))[0]
    assert not any(d.get("drifted") for d in new.drift)


def test_bit_identical_values_without_errors_are_not_drift(tmp_path):
    from heli_id.workflows.batch import compare_baseline
    from heli_id.io.params import Parameter, ParameterSet

    old = ParameterSet({"J_p": Parameter(0.0441, "kg*m^2", None, "hover"),
                        "l_c": Parameter(0.46, "m", None, "hover"),
                        "K_f": Parameter(0.133, "N/V", 0.001, "hover")}, rig_id="q")
    old.write(tmp_path / "old.toml")
    now = ParameterSet({"J_p": Parameter(0.0441, "kg*m^2", None, "hover"),
                        "l_c": Parameter(0.47, "m", None, "hover"),
                        "K_f": Parameter(0.133, "N/V", 0.001, "hover")}, rig_id="q")
    rows = {r["parameter"]: r for r in compare_baseline(now, str(tmp_path / "old.toml"), 3.0)}
    assert rows["J_p"]["sigma"] == 0 and not rows["J_p"]["drifted"]
    assert rows["K_f"]["sigma"] == 0 and not rows["K_f"]["drifted"]
    assert rows["l_c"]["drifted"]          # a given value that changed did change


def test_a_reused_run_draws_the_figures_it_stored(rig, tmp_path):
    """What the cache gives back is what was stored: every figure field (the colours that tie
    a model to its error trace, the second axis of the autocorrelation in samples) and every
    array."""
    import numpy as np

    from heli_id.workflows.batch import cache
    from heli_id.workflows.runner import run_experiment

    o = run_experiment("body-dynamics", [rig["files"]["body_dynamics_06.csv"]],
                       params=[rig["files"]["truth.toml"]])
    o.result = o.result.materialized()
    o.result.figures[0].series[0].color = "C3"
    cache.save(str(tmp_path / "entry"), "k", o)
    back = cache.load(str(tmp_path / "entry"), "k")
    assert len(back.result.figures) == len(o.result.figures)
    assert any(f.x2 is not None for f in o.result.figures)     # lags in samples on top
    for a, b in zip(o.result.figures, back.result.figures):
        assert (a.name, a.xlabel, a.ylabel, a.caption, a.band, a.kind, a.xscale, a.yscale,
                a.ylim, a.x2, list(a.vlines)) == (b.name, b.xlabel, b.ylabel, b.caption, b.band,
                                                  b.kind, b.xscale, b.yscale, b.ylim, b.x2,
                                                  list(b.vlines))
        for s, t in zip(a.series, b.series, strict=True):
            assert (s.label, s.style, s.color) == (t.label, t.style, t.color)
            np.testing.assert_array_equal(np.asarray(s.x, float), t.x)
            np.testing.assert_array_equal(np.asarray(s.y, float), t.y)


def test_rig_report_has_contents_bookmarks_and_page_numbers(rig, tmp_path):
    """A lab's rig report runs to 40 pages: its first page lists where each run begins, a
    bookmark leads to each run, and every page says which of how many it is."""
    from pypdf import PdfReader

    m = _manifest(tmp_path / "m.toml", "r7", rig["files"], STATIC)
    r = run_batch([m], str(tmp_path / "out"))[0]
    pdf = PdfReader(r.report_path)
    n = len(pdf.pages)
    texts = [p.extract_text() for p in pdf.pages]
    assert all(f"page {k} of {n}" in t for k, t in enumerate(texts, 1))
    contents = texts[0].split("Contents", 1)[1]
    starts = {}
    for line in contents.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2].isdigit():
            starts[parts[0]] = int(parts[2])
    assert list(starts) == ["calibration", "gravity", "motor"]       # in dependency order
    marks = {o.title: pdf.get_destination_page_number(o) + 1 for o in pdf.outline}
    for (name, exp, _, _) in STATIC:
        page = starts[name]
        assert marks[f"{name} ({exp})"] == page
        assert f"heli-id {exp} — r7, run {name}" in texts[page - 1]
        # the run's pages end where the next run's begin
        assert f"run {name}" not in texts[page - 2]
    assert starts["calibration"] == 2 and marks["Summary"] == 1


def test_a_value_identified_again_is_marked_superseded(rig, tmp_path):
    """Two releases fitted one after the other: the rig holds the later run's I_elev, and the
    summary says which value it replaced (values passed through unchanged are not listed)."""
    from pypdf import PdfReader

    from heli_id.io.params import read_params

    m = _manifest(tmp_path / "m.toml", "r8", rig["files"], STATIC + [
        ("release_a", "body-dynamics", "body_dynamics_03.csv", {}),
        ("release_b", "body-dynamics", "body_dynamics_06.csv", {})])
    r = run_batch([m], str(tmp_path / "out"))[0]
    assert not r.failed
    held = read_params(r.params_path).parameters["I_elev"]
    page = PdfReader(r.report_path).pages[0].extract_text()
    block = page.split("Superseded", 1)[1].split("Contents", 1)[0]
    lines = [ln for ln in block.splitlines() if ln.strip().startswith(("I_elev", "B_elev"))]
    assert len(lines) == 2, block
    i_line = next(ln for ln in lines if ln.strip().startswith("I_elev"))
    before, after = i_line.split(" -> ")
    assert before.endswith("(release_a)")
    from heli_id.report.document import rounded

    assert after.strip() == f"{rounded(held.value, held.stderr)} kg*m^2 (release_b)"
    assert before.split()[1] != rounded(held.value, held.stderr).split()[0]
    assert "calibration" not in block and "k_elev" not in block     # nothing else moved


def test_contents_are_right_when_the_summary_runs_over_pages(tmp_path):
    from pypdf import PdfReader

    from heli_id.workflows.batch import assemble_report
    from heli_id.report import Document, write_report

    runs = []
    for name, n_sections in (("first", 1), ("second", 200)):    # 1 page, then 3 pages
        p = tmp_path / f"{name}.pdf"
        write_report(Document(f"heli-id test — run {name}",
                              [(f"s{k}", ["line"]) for k in range(n_sections)]), p)
        runs.append((name, "sensor-calibration", str(p)))
    summary = [("Parameters", [f"p{k} = {k}" for k in range(150)])]      # 3 pages with it
    out = tmp_path / "rig.pdf"
    assemble_report(str(out), "heli-id batch — long", summary, runs)
    pdf = PdfReader(out)
    texts = [p.extract_text() for p in pdf.pages]
    n = len(texts)
    marks = {o.title: pdf.get_destination_page_number(o) + 1 for o in pdf.outline}
    contents = "".join(texts).split("Contents", 1)[1]
    listed = {ln.split()[0]: int(ln.split()[2]) for ln in contents.splitlines()
              if len(ln.split()) == 3 and ln.split()[2].isdigit()}
    assert marks["Summary"] == 1 and marks["first (sensor-calibration)"] == listed["first"]
    assert marks["second (sensor-calibration)"] == listed["second"] == listed["first"] + 1
    assert listed["first"] > 2                     # the summary took more than one page
    assert "run first" in texts[listed["first"] - 1] and "run first" not in \
        texts[listed["first"] - 2]
    assert n == listed["second"] + len(PdfReader(runs[1][2]).pages) - 1
    assert all(f"page {k} of {n}" in t for k, t in enumerate(texts, 1))
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
