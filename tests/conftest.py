"""Shared fixtures: virtual-rig datasets with known truth, in-memory records, the CLI runner."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from heli_id.io.params import read_params
from heli_id.io.record import Record

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "real" / "quanser-lab"


@pytest.fixture(scope="session")
def rig(tmp_path_factory):
    """A virtual CE150 (seed 7, not the bundled one): its logs and its truth."""
    from heli_id.virtual import ce150

    out = tmp_path_factory.mktemp("virtual-ce150")
    files = ce150.generate(out, seed=7, rig_id="ce150-test")
    truth = read_params(files["truth.toml"])
    return {"files": files, "truth": {k: p.value for k, p in truth.parameters.items()},
            "dir": out}


@pytest.fixture(scope="session")
def quanser_rig(tmp_path_factory):
    """A virtual Quanser (seed 4), generated once for every module that fits it: its logs'
    folder, the files, the truth and the truth file. Tests write into their own tmp_path."""
    from heli_id.virtual import quanser

    out = tmp_path_factory.mktemp("virtual-quanser")
    files = quanser.generate(out, seed=4, rig_id="quanser-test")
    truth = {k: p.value for k, p in read_params(files["truth.toml"]).parameters.items()}
    return {"files": files, "dir": str(out), "truth": truth, "truth_file": files["truth.toml"]}


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    """``heli-id demo`` run once from the top folder, into a temporary reports folder:
    (click result, reports folder)."""
    from click.testing import CliRunner

    from heli_id.cli import cli

    out = tmp_path_factory.mktemp("demo") / "reports"
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        res = CliRunner().invoke(cli, ["demo", "--out", str(out)])
    finally:
        os.chdir(cwd)
    return res, out


@pytest.fixture()
def runner():
    from click.testing import CliRunner

    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart already
        return CliRunner()


def make_record(columns, meta=None, path="memory.csv", text=None) -> Record:
    cols = {k: np.asarray(v, float) for k, v in columns.items()}
    return Record(path=path, columns=cols, meta=dict(meta or {}), text=dict(text or {}),
                  sha256="0" * 64)


def within(value, truth, se, k=4.0, rel=None):
    """The truth-within-k-sigma-and-relative-tolerance check of every fit test."""
    ok = abs(value - truth) <= k * se
    if rel is not None:
        ok = ok and abs(value - truth) <= rel * abs(truth)
    return ok


def write(path: Path, text: str) -> str:
    path.write_text(text)
    return os.fspath(path)
