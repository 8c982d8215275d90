"""The Python API (heli_id.api): the README's example runs; its results are the command
line's (the same numbers as ``--json``); every keyword is a command-line option with - → _,
and an unknown keyword is refused (a meta-test in the manner of python-control's
kwargs_test)."""

from __future__ import annotations

import inspect
import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from heli_id import api, experiments
from heli_id.cli import cli

ROOT = Path(__file__).resolve().parent.parent
C = ROOT / "datasets" / "ce150-a"


def readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- api-example[^>]*-->\s*```python\n(.*?)```\s*<!-- /api-example -->",
                  text, re.S)
    assert m, "README: the api example is missing"
    return m.group(1)


def test_readme_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = readme_example().replace('"datasets/', f'"{ROOT}/datasets/')
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    # it wrote what it said, and nothing else
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cal.toml"]
    truth = dict(__import__("tomllib").loads((C / "truth.toml").read_text())["parameters"])
    k = ns["cal"].values["k_elev"], ns["cal"].stderr["k_elev"]
    assert abs(k[0] - truth["k_elev"]["value"]) < 4 * k[1] + 0.01 * truth["k_elev"]["value"]
    assert ns["grav"].parameters["tau_g"].experiment == "gravity-torque"
    assert ns["lin"].poles.size == len(ns["lin"].data["poles"]) > 0


def cli_json(args, report_flag=True):
    res = CliRunner().invoke(cli, [*args, "--json"] + (["--no-report"] if report_flag else []))
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_fit_is_the_command_lines_fit():
    args = ["fit", "tf", str(C / "arx_prbs.csv"), "--input", "u1", "--output", "y_elev",
            "--poles", "2", "--t-start", "5"]
    ref = cli_json(args)
    f = api.fit_tf(C / "arx_prbs.csv", input=["u1"], output="y_elev", poles=2, t_start=5.0)
    assert f.to_json()["parameters"] == ref["parameters"]
    for k, p in ref["parameters"].items():
        assert f.values[k] == p["value"] and f.stderr[k] == p["stderr"]
    cov = f.covariance
    se = np.array([f.stderr[n] for n in cov.names])
    np.testing.assert_allclose(np.sqrt(np.diag(cov.matrix)), se, rtol=1e-12)
    figs = f.figures(draw=False)
    assert figs and all(hasattr(x, "series") for x in figs)


def test_fit_writes_the_command_lines_parameter_file(tmp_path):
    out_cli, out_api = tmp_path / "cli.toml", tmp_path / "api.toml"
    res = CliRunner().invoke(cli, ["fit", "sensor-calibration", str(C / "calibration.csv"),
                                   "-o", str(out_cli), "--no-report"])
    assert res.exit_code == 0, res.output
    api.fit("sensor-calibration", C / "calibration.csv").to_params(out_api)
    import tomllib

    a, b = (tomllib.loads(p.read_text()) for p in (out_cli, out_api))
    assert a["parameters"] == b["parameters"]


def test_linearize_is_the_command_lines():
    ref = cli_json(["model", "linearize", str(C / "truth.toml"), "--elev", "0.5"], False)
    got = api.linearize(C / "truth.toml", elev=0.5).data
    np.testing.assert_allclose(np.array(got["poles"]), np.array(ref["poles"]), rtol=1e-12)


def functions_with_kwargs():
    return [(n, f) for n, f in inspect.getmembers(api, inspect.isfunction)
            if f.__module__ == api.__name__ and not n.startswith("_") and any(
                p.kind is p.VAR_KEYWORD for p in inspect.signature(f).parameters.values())]


def test_every_kwargs_function_is_checked():
    assert {n for n, _ in functions_with_kwargs()} == {"fit", "fit_tf", "fit_greybox", "fit_hw",
                                                       "excite"}


@pytest.mark.parametrize("name, fn", functions_with_kwargs())
def test_unknown_keywords_refused(name, fn, tmp_path):
    args = ("tf", tmp_path / "none.csv") if name == "fit" else (tmp_path / "none.csv",)
    kw = {}
    if name == "excite":
        args, kw = ("prbs",), {"duration": 1.0, "amplitude": 0.1, "clock": 0.1}
    with pytest.raises(TypeError, match="unexpected keyword argument 'no_such_option'"):
        fn(*args, no_such_option=1, **kw)


def test_public_functions_have_numpydoc_docstrings():
    for n, f in inspect.getmembers(api, inspect.isfunction):
        if f.__module__ == api.__name__ and not n.startswith("_"):
            assert f.__doc__ and f.__doc__.strip(), n
    for n in ("fit", "validate", "simulate", "linearize"):
        doc = getattr(api, n).__doc__
        assert "Parameters\n    ----------" in doc and "Returns\n    -------" in doc, n


OUTPUT_FLAGS = {"output", "report", "no_report", "json", "figures", "format", "help"}


@pytest.mark.parametrize("name", experiments.names())
def test_keywords_are_the_command_line_options(name):
    from heli_id.cli.fit import make_command

    cmd = make_command(name)
    flags = set()
    for p in cmd.params:
        longs = [o for o in p.opts if o.startswith("--")]
        if longs:
            flags.add(longs[0][2:].replace("-", "_"))
    exp_output = any(o.name == "output" for o in experiments.get(name).all_options())
    expected = flags - (OUTPUT_FLAGS - ({"output"} if exp_output else set()))
    assert set(api.option_names(name)) == expected
