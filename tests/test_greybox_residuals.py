"""fit greybox and validate test each output's residuals against every input, and say the same
of the same residuals: a record whose output is driven mostly by u1, with a fast path from u0
the model lacks (the Quanser log's elevation, correlated most with Fd though Fs drives it)."""

from __future__ import annotations

import json
import os

import numpy as np

from heli_id.cli import cli
from heli_id.io.csv import write_csv

from conftest import within, write

MODEL = '''
import casadi as ca

STATES = ["x"]
INPUTS = ["u0", "u1"]
OUTPUTS = ["x"]
PARAMETERS = {
    "b": {"value": 1.0, "lower": 0.0, "unit": "1"},
    "T": {"value": 1.0, "lower": 0.01, "unit": "s"},
}

def ode(x, u, p):
    return ca.vertcat((p["b"] * u[1] - x[0]) / p["T"])
'''
B, T, DT = 2.0, 0.5, 0.02


def _record(path, seed=3, n=3000):
    """x: u1's first-order lag (gain B, T s) plus a lag of u0 (gain 0.15, 0.05 s) the model
    lacks, both exact for inputs held over a sample, white noise 0.01 on top."""
    rng = np.random.default_rng(seed)
    u0, u1 = (np.repeat(np.sign(rng.standard_normal(n // 20 + 1)), 20)[:n] for _ in range(2))
    a, a0 = np.exp(-DT / T), np.exp(-DT / 0.05)
    x, z = np.zeros(n), np.zeros(n)
    for k in range(n - 1):
        x[k + 1] = a * x[k] + (1 - a) * B * u1[k]
        z[k + 1] = a0 * z[k] + (1 - a0) * 0.15 * u0[k]
    y = x + z + 0.01 * rng.standard_normal(n)
    write_csv(path, {"t [s]": np.arange(n) * DT, "u0": u0, "u1": u1, "x": y})
    return os.fspath(path)


def test_fit_and_validate_test_every_input_and_agree(runner, tmp_path):
    model = write(tmp_path / "lag.py", MODEL)
    rec = _record(tmp_path / "rec.csv")
    out = tmp_path / "lag.toml"
    res = runner.invoke(cli, ["fit", "greybox", rec, "--model", model, "--x0", "zero",
                              "-o", str(out), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    p = {q["name"]: q for q in doc["parameters"]} if isinstance(doc["parameters"], list) \
        else doc["parameters"]
    for name, truth in (("b", B), ("T", T)):
        assert within(p[name]["value"], truth, p[name]["stderr"], k=4, rel=0.05), p[name]
    fit = doc["diagnostics"]["residual_tests"]["x"]
    assert set(fit["input_residual_p"]) == {"u0", "u1"}
    assert fit["input_residual_p"]["u0"] < 1e-3 < 0.01 < fit["input_residual_p"]["u1"]
    said = [w for w in doc["warnings"] if "correlate with the input" in w]
    assert len(said) == 1 and "with u0" in said[0]
    res = runner.invoke(cli, ["validate", str(out), rec, "--model", model, "--json"])
    assert res.exit_code == 0, res.output
    val = json.loads(res.stdout)
    tests = val["diagnostics"]["residual_tests"]["x"]
    assert tests["input_residual_p"] == fit["input_residual_p"]
    warned = [w.split("warning: ", 1)[1] for w in res.stderr.splitlines()
              if "correlate with the input" in w]
    assert warned == said
