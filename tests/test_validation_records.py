"""Validation records: fit % and RMSE as MATLAB's compare defines them, the JSON shape, and the
"does not carry over" warning."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.solvers.validation_records import (ValidationRecord, carry_over_warnings,
                                                validation_record)


def test_fit_percent_and_rmse_by_their_definitions():
    rng = np.random.default_rng(0)
    t = np.arange(200) * 0.1
    y = np.sin(t)
    yhat = y + 0.1 * rng.standard_normal(t.size)
    r = validation_record(file="v.csv", t=t, y={"y": y}, yhat={"y": yhat}, x0="zero",
                          single=True)
    e = y - yhat
    assert r.fit_percent == pytest.approx(100 * (1 - np.sqrt(e @ e) /
                                                 np.sqrt(((y - y.mean()) ** 2).sum())), rel=1e-12)
    assert r.rmse == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-12)
    assert r.window == (0.0, pytest.approx(19.9))
    js = r.to_json()
    assert js == {"file": "v.csv", "window": [0.0, pytest.approx(19.9)], "x0": "zero",
                  "fit_percent": pytest.approx(r.fit_percent), "rmse": pytest.approx(r.rmse)}
    # a perfect model is 100 %, the mean 0 %
    assert validation_record(file="v", t=t, y={"y": y}, yhat={"y": y}, x0="fit",
                             single=True).fit_percent == 100.0
    assert validation_record(file="v", t=t, y={"y": y}, yhat={"y": np.full_like(y, y.mean())},
                             x0="fit", single=True).fit_percent == pytest.approx(0, abs=1e-12)


def test_several_outputs_are_keyed_and_mismatches_refused():
    t = np.arange(50.0)
    y = {"a": np.sin(t), "b": np.cos(t)}
    r = validation_record(file="v", t=t, y=y, yhat={"a": y["a"], "b": 0 * t}, x0="estimate",
                          single=False)
    assert r.fit_percent["a"] == 100.0 and r.fit_percent["b"] == pytest.approx(
        100 * (1 - np.linalg.norm(y["b"]) / np.linalg.norm(y["b"] - y["b"].mean())))
    assert set(r.to_json()["rmse"]) == {"a", "b"} and r.rmse["a"] == 0.0
    with pytest.raises(ValueError):
        validation_record(file="v", t=t, y=y, yhat={"a": y["a"]}, x0="zero", single=False)
    with pytest.raises(ValueError):
        validation_record(file="v", t=t, y=y, yhat=y, x0="zero", single=True)
    with pytest.raises(Exception):            # frozen, built by keyword
        r.x0 = "zero"
    with pytest.raises(TypeError):
        ValidationRecord("v", (0, 1), "zero", 1.0, 1.0)


def test_carry_over_warning_only_beyond_ten_points():
    rec = lambda fp: ValidationRecord(file="next.csv", window=(0, 1), x0="zero",  # noqa: E731
                                      fit_percent=fp, rmse=0.1)
    assert carry_over_warnings(85.0, [rec(76.0)]) == []
    (w,) = carry_over_warnings(85.0, [rec(74.0)])
    assert "next.csv" in w and "74.0 %" in w and "85.0 %" in w
    assert all(k in w for k in ("window", "operating point", "initial state", "delay",
                                "structure"))
    many = carry_over_warnings({"a": 90.0, "b": 90.0}, [rec({"a": 89.0, "b": 50.0}),
                                                          rec({"a": 95.0, "b": 85.0})])
    assert len(many) == 1 and "b 50.0 %" in many[0] and "a 89.0" not in many[0]
