"""The command line: help everywhere, the fit/merge/demo contract, exit codes, refusals that
write nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import tomllib

import click
import pytest

from heli_id import experiments
from heli_id.cli import cli

from conftest import within, write


def _walk(cmd, ctx, path=()):
    yield path, cmd
    if isinstance(cmd, click.Group):
        for name in cmd.list_commands(ctx):
            sub = cmd.get_command(ctx, name)
            yield from _walk(sub, ctx, path + (name,))


def test_every_command_has_help(runner):
    ctx = click.Context(cli)
    seen = 0
    for path, cmd in _walk(cli, ctx):
        assert (cmd.help or "").strip(), f"{' '.join(path)} has no help text"
        res = runner.invoke(cli, [*path, "--help"])
        assert res.exit_code == 0, (path, res.output)
        for p in cmd.params:
            if isinstance(p, click.Option) and not p.hidden:
                assert p.help, f"{' '.join(path)} {p.opts[0]} has no help"
        seen += 1
    assert seen >= 3 + len(experiments.names())


def test_help_is_fast_and_light():
    code = ("import sys, time; t = time.perf_counter(); from heli_id.cli import cli; "
            "heavy = [m for m in ('numpy', 'scipy', 'pandas', 'casadi', 'matplotlib') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "heli_id", "--help"], capture_output=True, check=True)
    assert time.perf_counter() - t0 < 5.0   # generous in CI; the benchmark measures it


def test_fit_chain_writes_params_report_and_json(rig, runner, tmp_path):
    f = rig["files"]
    cal = tmp_path / "cal.toml"
    res = runner.invoke(cli, ["fit", "sensor-calibration", f["calibration.csv"], "-o", str(cal)])
    assert res.exit_code == 0, res.output
    assert cal.exists() and (tmp_path / "cal.pdf").exists()
    g = tmp_path / "g.toml"
    res = runner.invoke(cli, ["fit", "gravity-torque", f["gravity_torque.csv"], "--params",
                              str(cal), "-o", str(g), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["experiment"] == "gravity-torque"
    assert set(doc["parameters"]["tau_g"]) == {"value", "stderr", "unit"}
    assert doc["parameters"]["tau_g"]["unit"] == "N*m" and "rmse" in doc["diagnostics"]
    assert not (tmp_path / "g.pdf").exists()
    toml = tomllib.loads(g.read_text())
    assert toml["rig"]["id"] == "ce150-test"
    for k, rel in (("k_elev", 2e-3), ("tau_g", 0.01)):     # written as fitted, truth within
        p = toml["parameters"][k]
        assert within(p["value"], rig["truth"][k], p["stderr"], k=4, rel=rel), (k, p)
    assert doc["parameters"]["tau_g"]["value"] == toml["parameters"]["tau_g"]["value"]
    prov = toml["provenance"][-1]
    assert prov["experiment"] == "gravity-torque" and len(prov["inputs"][0]["sha256"]) == 64
    assert "command" in prov and prov["diagnostics"]["dof"] == 7
    m = tmp_path / "m.toml"
    figs = tmp_path / "figs"
    res = runner.invoke(cli, ["fit", "motor-static", f["motor_static.csv"], "--params", str(g),
                              "-o", str(m), "--report", str(tmp_path / "motor.pdf"),
                              "--figures", str(figs), "--format", "svg"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "motor.pdf").read_bytes()[:5] == b"%PDF-"
    assert any(p.endswith(".svg") for p in os.listdir(figs))
    # merge
    rigf = tmp_path / "rig.toml"
    res = runner.invoke(cli, ["params", "merge", str(cal), str(g), str(m), "-o", str(rigf)])
    assert res.exit_code == 0, res.output
    merged = tomllib.loads(rigf.read_text())
    for k, src in (("k_elev", cal), ("tau_g", g), ("a1", m), ("b1", m)):
        assert merged["parameters"][k] == tomllib.loads(src.read_text())["parameters"][k]
    assert [p["experiment"] for p in merged["provenance"]] == [
        "sensor-calibration", "gravity-torque", "motor-static"]


def test_init_and_window_options(rig, runner, tmp_path):
    f = rig["files"]
    res = runner.invoke(cli, ["fit", "gravity-torque", f["gravity_torque.csv"], "--set",
                              "rig=ce150-test", "--init", "tau_g=0.02", "--json", "--params",
                              str(_cal(runner, rig, tmp_path))])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["fit", "gravity-torque", f["gravity_torque.csv"], "--init",
                              "a1=0.1"])
    assert res.exit_code == 1 and "not a parameter this experiment fits" in res.stderr
    # a start the fit has no use for is said, not dropped in silence: a closed-form fit warns
    # (the parameter is its own), a fit of no parameters by name refuses, saying why
    res = runner.invoke(cli, ["fit", "sensor-calibration", f["calibration.csv"], "--init",
                              "k_elev=0.1", "--no-report"])
    assert res.exit_code == 0 and "--init k_elev: not used" in res.stderr, res.output
    # a start so far off that the fit ends where the data determine nothing: refused (it
    # wrote tau_g = 1e140 ± inf, exit 0, a file every reader refuses)
    out = tmp_path / "far.toml"
    res = runner.invoke(cli, ["fit", "gravity-torque", f["gravity_torque.csv"], "--set",
                              "rig=ce150-test", "--init", "tau_g=1e140", "--params",
                              str(_cal(runner, rig, tmp_path)), "-o", str(out), "--no-report"])
    assert res.exit_code == 1 and "determine none of its parameters" in res.stderr, res.output
    assert not out.exists()
    res = runner.invoke(cli, ["fit", "arx", f["arx_prbs.csv"], "--init", "a1=0.1"])
    assert res.exit_code == 1 and "takes no starting values (an ARX model is linear" in \
        res.stderr, res.output


def _cal(runner, rig, tmp_path):
    p = tmp_path / "cal0.toml"
    runner.invoke(cli, ["fit", "sensor-calibration", rig["files"]["calibration.csv"], "-o",
                        str(p), "--no-report"])
    return p


BAD = {
    "missing column": ("t,u1\n0,0.1\n1,0.2\n2,0.3\n", r"missing column '(y_elev' or 'elev|elev' or 'y_elev)'"),
    "non-numeric cell": ("t,u1,y_elev\n0,0.1,x\n1,0.2,0.1\n", r"column 'y_elev', line 2: 'x' is not a number"),
    "NaN in a used signal": ("t,u1,y_elev\n0,0.1,nan\n1,0.2,0.1\n2,0.3,0.2\n", r"column 'y_elev', line 2: NaN"),
    "Inf in a used signal": ("t,u1,y_elev\n0,inf,0.1\n1,0.2,0.1\n2,0.3,0.2\n", r"column 'u1', line 2: Inf"),
    "time not increasing": ("t,u1,y_elev\n0,0.1,0\n0,0.2,0.1\n", r"column 't', line 3: time is not strictly increasing"),
    "unknown unit": ("t [parsec],u1,y_elev\n0,0.1,0\n", r"unknown unit \[parsec\]"),
    "duplicate column": ("t,u1,u1,y_elev\n0,0.1,0.1,0\n", r"duplicate column 'u1'"),
    "too few points": ("u1,y_elev\n0.1,-0.4\n0.2,-0.3\n", r"too few"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_refusals_exit_1_one_line_nothing_written(runner, tmp_path, case):
    import re

    text, pattern = BAD[case]
    data = write(tmp_path / "bad.csv", text)
    g = tmp_path / "g.toml"
    g.write_text('[heli_id]\nschema = 1\n[parameters.tau_g]\nvalue = 0.04\nunit = "N*m"\n'
                 '[parameters.k_elev]\nvalue = 0.318\nunit = "MU/rad"\n'
                 '[parameters.y_elev0]\nvalue = -0.5\nunit = "MU"\n')
    before = set(os.listdir(tmp_path))
    res = runner.invoke(cli, ["fit", "motor-static", data, "--params", str(g),
                              "-o", str(tmp_path / "out.toml")])
    assert res.exit_code == 1, (case, res.output)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("heli-id: error: "), lines
    assert re.search(pattern, lines[0]), lines[0]
    if case != "too few points":
        assert data in lines[0]
    assert set(os.listdir(tmp_path)) == before
    assert res.stdout == ""


def test_missing_constant_names_the_set_option(runner, tmp_path):
    data = write(tmp_path / "g.csv", "delta_m,elev\n0.01,0.3\n0.02,0.5\n0.03,0.7\n")
    res = runner.invoke(cli, ["fit", "gravity-torque", data])
    assert res.exit_code == 1
    assert "needs metadata 'l0'" in res.stderr and "--set l0=VALUE" in res.stderr


def test_usage_errors_exit_2(runner):
    assert runner.invoke(cli, ["fit", "motor-static"]).exit_code == 2
    assert runner.invoke(cli, ["fit", "motor-static", "x.csv", "--model", "magic"]).exit_code == 2
    assert runner.invoke(cli, ["nonsense"]).exit_code == 2


def test_demo_runs_on_bundled_datasets(demo):
    res, out = demo
    assert res.exit_code == 0, res.output
    for rig in ("ce150-a", "quanser-a", "twin-rotor"):
        assert (out / rig / "params.toml").exists() and (out / rig / "report.pdf").exists()
    root = os.path.dirname(os.path.dirname(__file__))
    checks = {"ce150-a": (("k_elev", 2e-3), ("tau_g", 0.01), ("tau_gext", 0.02), ("a1", 0.05),
                          ("I_elev", 0.01), ("T1", 0.05), ("K_r", 0.2), ("K_gyro", 0.1)),
              "quanser-a": (("V_s0", 0.02), ("V_dz", 0.1), ("K1", 0.05), ("K2", 0.05),
                            ("K3", 0.05)),
              "twin-rotor": (("com_a", 0.02), ("weight", 0.005), ("period", 1e-4),
                             ("I_O", 0.02), ("I_C", 0.05), ("I_xy", 0.02), ("I_max", 0.01),
                             ("alpha", 0.02))}
    for name, keys in checks.items():
        rig = tomllib.loads((out / name / "params.toml").read_text())["parameters"]
        truth = tomllib.loads(open(os.path.join(root, "datasets", name, "truth.toml")).read())
        for k, rel in keys:
            p, t = rig[k], truth["parameters"][k]["value"]
            assert within(p["value"], t, p["stderr"], k=5, rel=rel), (name, k, p, t)
    assert "failed" not in res.stdout and "skipped" not in res.stdout


def test_manifests_are_the_demo_chains(tmp_path):
    """experiments/*.toml are written from the same chains as the demo (no drift)."""
    from heli_id.workflows.demo import write_manifests

    root = os.path.dirname(os.path.dirname(__file__))
    for p in write_manifests(str(tmp_path / "experiments"), str(tmp_path / "datasets")):
        ours = open(os.path.join(root, "experiments", os.path.basename(p))).read()
        assert ours == open(p).read(), p
