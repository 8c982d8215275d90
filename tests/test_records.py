"""Records: CSV/HDF5 loading, units, metadata, and every refusal of interface.md."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_id.errors import InputError
from heli_id.io.load import load_records
from heli_id.io.csv import parse_assignment

from conftest import write


def test_csv_metadata_units_and_delimiters(tmp_path):
    p = write(tmp_path / "a.csv", "# rig: ce150-x\n# delta_m: 0.02\n# flag: true\n"
              "# l0 [mm]: 150\n# just a remark\n"
              "t [ms];elev [deg];u1\n0;0;0.1\n10;90;0.2\n20;180;0.3\n")
    (r,) = load_records(p)
    assert r.meta == {"rig": "ce150-x", "delta_m": 0.02, "flag": True, "l0": pytest.approx(0.15)}
    np.testing.assert_allclose(r.signal("t"), [0, 0.01, 0.02])
    np.testing.assert_allclose(r.signal("elev"), [0, math.pi / 2, math.pi])
    assert len(r.sha256) == 64 and r.lines.tolist() == [7, 8, 9]


def test_tab_delimited_and_set_override(tmp_path):
    p = write(tmp_path / "b.csv", "# delta_m: 0.02\nu1\ty_elev\n0.1\t0.2\n0.2\t0.3\n")
    (r,) = load_records(p, overrides={"delta_m": 0.05})
    assert r.meta["delta_m"] == 0.05
    assert r.signal("y_elev").tolist() == [0.2, 0.3]


def test_assignment_units():
    assert parse_assignment("delta_m [g]=20") == ("delta_m", pytest.approx(0.02))
    assert parse_assignment("rig=ce150-b") == ("rig", "ce150-b")
    with pytest.raises(InputError, match="KEY=VALUE"):
        parse_assignment("delta_m")


@pytest.mark.parametrize("text, message", [
    ("t,u1\n0,1\n0.1,abc\n", r"column 'u1', line 3: 'abc' is not a number"),
    ("t,u1\n0,1\n0,2\n", r"column 't', line 3: time is not strictly increasing"),
    ("t,u1,u1\n0,1,1\n", r"duplicate column 'u1'"),
    ("t [fortnight],u1\n0,1\n", r"unknown unit \[fortnight\]"),
    ("t [mm],u1\n0,1\n", r"unit \[mm\] is a length, but t is a time"),
    ("t,u1\n0,1\n1,2,3\n", r"line 3: 3 cells, but the header has 2"),
    ("# only: comments\n", r"no header row"),
])
def test_refusals_name_file_and_place(tmp_path, text, message):
    p = write(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=message) as e:
        load_records(p)
    assert str(e.value).startswith(p) and "\n" not in str(e.value)


def test_nan_and_inf_refused_only_when_used(tmp_path):
    p = write(tmp_path / "n.csv", "t,u1,spare\n0,1,nan\n1,inf,\n2,1,1\n")
    (r,) = load_records(p)
    assert np.isnan(r.columns["spare"][0])            # unused: fine
    with pytest.raises(InputError, match=r"column 'u1', line 3: Inf in a used signal"):
        r.signal("u1")
    with pytest.raises(InputError, match=r"missing column 'y_elev'"):
        r.signal("y_elev")


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_records(tmp_path / "nope.csv")


def test_hdf5_runs(tmp_path):
    h5py = pytest.importorskip("h5py")
    p = tmp_path / "runs.h5"
    with h5py.File(p, "w") as f:
        for name, level in (("step_a", 0.3), ("step_b", 0.5)):
            g = f.create_group(name)
            g.create_dataset("t", data=np.arange(5) * 0.01)
            g.create_dataset("u1", data=np.full(5, level))
            g.create_dataset("elev [deg]", data=np.full(5, 10.0))
            g.attrs["rig"] = "ce150-h"
            g.attrs["delta_m"] = 0.01
    runs = load_records(p)
    assert [r.run for r in runs] == ["step_a", "step_b"]
    assert runs[1].signal("u1")[0] == 0.5 and runs[0].meta["delta_m"] == 0.01
    np.testing.assert_allclose(runs[0].signal("elev"), math.radians(10))
    (one,) = load_records(p, run="step_b")
    assert one.run == "step_b"
    with pytest.raises(InputError, match="no run named 'step_c'"):
        load_records(p, run="step_c")


def test_hdf5_root_run(tmp_path):
    h5py = pytest.importorskip("h5py")
    p = tmp_path / "root.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("t", data=[0.0, 0.0, 1.0])
        f.create_dataset("u1", data=[1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="time is not strictly increasing"):
        load_records(p)
