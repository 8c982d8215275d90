"""Parameter files: TOML round trip, merge order, refusals, atomic writes."""

from __future__ import annotations

import os
import tomllib

import pytest

from heli_id.errors import InputError
from heli_id.io import atomic
from heli_id.io.params import Parameter, ParameterSet, merge_params, read_params


def _set(**vals):
    from heli_id.models.ce150 import UNITS

    return ParameterSet({k: Parameter(v, UNITS[k], 0.1 * v, "gravity-torque")
                         for k, v in vals.items()},
                        rig_id="ce150-a", rig_kind="ce150",
                        provenance=[{"experiment": "gravity-torque",
                                     "inputs": [{"path": "x.csv", "sha256": "ab" * 32}],
                                     "diagnostics": {"rmse": 1e-3, "dof": 6}}])


def test_round_trip_follows_interface(tmp_path):
    p = tmp_path / "g.toml"
    _set(tau_g=0.0383).write(p)
    doc = tomllib.loads(p.read_text())
    assert doc["heli_id"]["schema"] == 1 and doc["heli_id"]["created"].endswith("Z")
    assert doc["rig"] == {"id": "ce150-a", "kind": "ce150"}
    assert doc["parameters"]["tau_g"] == {"value": 0.0383, "stderr": pytest.approx(0.00383),
                                          "unit": "N*m", "experiment": "gravity-torque"}
    assert doc["provenance"][0]["inputs"][0]["sha256"] == "ab" * 32
    back = read_params(p)
    assert back.parameters["tau_g"].value == 0.0383 and back.rig_id == "ce150-a"


def test_merge_later_wins_and_keeps_provenance(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    _set(tau_g=1.0, a1=2.0).write(a)
    s = _set(tau_g=3.0)
    s.provenance = [{"experiment": "other"}]
    s.write(b)
    m = merge_params([a, b])
    assert m.parameters["tau_g"].value == 3.0 and m.parameters["a1"].value == 2.0
    assert [p["experiment"] for p in m.provenance] == ["gravity-torque", "other"]


def test_merge_refuses_different_rigs(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    _set(tau_g=1.0).write(a)
    s = _set(tau_g=1.0)
    s.rig_id = "ce150-b"
    s.write(b)
    with pytest.raises(InputError, match="different rigs"):
        merge_params([a, b])


@pytest.mark.parametrize("text, message", [
    ("not toml [", "not a valid TOML"),
    ("[x]\ny = 1\n", "not a heli-id parameter file"),
    ("[heli_id]\nschema = 1\n[parameters.a]\nunit = 'x'\n", r"\[parameters.a\] has no 'value'"),
    ("[heli_id]\nschema = 1\n[parameters.a]\nvalue = 'x'\nunit = 'x'\n", "is not a number"),
    ("[heli_id]\nschema = 9\n", "schema 9 is not supported"),
    ('[heli_id]\nschema = "1"\n', r'\[heli_id\] schema = "1": the schema is the integer 1 '
                                   r'\(schema = 1\)$'),
    ("[heli_id]\nschema = true\n", "schema = true: the schema is the integer 1"),
    ("[heli_id]\nschema = 1.0\n", "schema = 1.0: the schema is the integer 1"),
])
def test_bad_parameter_files(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=message):
        read_params(p)


def test_a_parameter_file_saved_with_a_byte_order_mark_is_read(tmp_path):
    """An editor's "UTF-8 with BOM": read as the same file (the CSV reader accepts it too)."""
    p = tmp_path / "g.toml"
    _set(tau_g=0.0383).write(p)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert read_params(bom).parameters["tau_g"].value == 0.0383
    assert read_params(bom).parameters == read_params(p).parameters


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.toml"
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(target) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            raise RuntimeError("interrupted")
    assert os.listdir(tmp_path) == []
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(target) as tmp:
            raise RuntimeError("interrupted")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["out.toml"]
