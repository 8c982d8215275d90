"""The compiled record loops (heli_id.solvers.compiled): the same numbers as CasADi's virtual
machine, built once per model and reused from the disk cache by later processes, and the
virtual machine whenever no compiler is there or the cache cannot be written."""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

from heli_id.solvers import compiled


def _model():
    import casadi as ca

    from heli_id.solvers.greybox.sensitivity import rk4_step, sens_functions

    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 3)
    f = ca.Function("f", [x, u, p], [ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - p[1] * x[1]
                                                + p[2] * u[0])])
    h = ca.Function("h", [x, u, p], [x[0]])
    step, out, nc = sens_functions(f, h, 2, 1, 3, 1, [0, 1, 2], 0.01, 1, 2)
    return rk4_step(f, 2, 1, 3, 0.01, 1), h, step, out, nc


def _inputs(n=500):
    rng = np.random.default_rng(0)
    return np.repeat(rng.standard_normal(n // 10), 10)[None, :n], np.array([4.0, 0.3, 2.0])


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HELI_ID_CACHE", str(tmp_path))
    monkeypatch.delenv("HELI_ID_NO_COMPILE", raising=False)
    if compiled.find_compiler() is None:
        pytest.skip("no C compiler on this machine")
    return tmp_path


def test_compiled_equals_the_virtual_machine(cache):
    F, h, step, out, nc = _model()
    U, p = _inputs()
    x0 = np.array([0.3, 0.0])
    xa0 = np.r_[x0, np.eye(2, 2 + 3).ravel(order="F")]
    for fn, args, kw in ((F, (h,), dict(nx=2, sens=False)),
                         (step, (out,), dict(nx=2 * (1 + nc), sens=True))):
        c = compiled.record_loop(fn, *args, kw["nx"], 1, 3, U.shape[1], kw["sens"], end=True)
        v = compiled._vm_loop(fn, *args, kw["nx"], 1, 3, U.shape[1], kw["sens"], True)
        assert isinstance(c, compiled._Loop)
        start = xa0 if kw["sens"] else x0
        for a, b in zip(c(start, U, p), v(start, U, p)):
            if a is None:
                assert b is None
                continue
            assert a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    # the sensitivities are the derivatives: a finite difference in p[0] agrees
    c = compiled.record_loop(step, out, 2 * (1 + nc), 1, 3, U.shape[1], True)
    Y, dY = c(xa0, U, p)
    eps = 1e-6
    Yp = c(xa0, U, p + [eps, 0, 0])[0]
    np.testing.assert_allclose((Yp - Y)[0] / eps, dY[2], rtol=1e-4, atol=1e-7)


def test_built_once_then_reused(cache, monkeypatch):
    F, h, *_ = _model()
    compiled.record_loop(F, h, 2, 1, 3, 100, False)
    libs = [f for f in os.listdir(compiled.cache_dir()) if f.endswith(".so")]
    assert len(libs) == 1

    def no_compiler(*a, **k):
        raise AssertionError("compiled again")
    monkeypatch.setattr(subprocess, "run", no_compiler)
    loop = compiled.record_loop(F, h, 2, 1, 3, 100, False)
    assert isinstance(loop, compiled._Loop)
    # a different model is a different library (the key is the expression, not the name)
    import casadi as ca

    x, u, pp = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 3)
    h2 = ca.Function("h", [x, u, pp], [2 * x[0]])
    monkeypatch.undo()
    monkeypatch.setenv("HELI_ID_CACHE", str(cache))
    compiled.record_loop(F, h2, 2, 1, 3, 100, False)
    assert len([f for f in os.listdir(compiled.cache_dir()) if f.endswith(".so")]) == 2


def test_no_compiler_means_the_virtual_machine(monkeypatch, tmp_path):
    monkeypatch.setenv("HELI_ID_CACHE", str(tmp_path))
    monkeypatch.setenv("HELI_ID_NO_COMPILE", "1")
    F, h, *_ = _model()
    loop = compiled.record_loop(F, h, 2, 1, 3, 100, False)
    assert not isinstance(loop, compiled._Loop)
    U, p = _inputs(100)
    Y, dY = loop(np.array([0.3, 0.0]), U, p)
    assert Y.shape == (1, 100) and dY is None and np.isfinite(Y).all()
    assert not os.listdir(tmp_path)


def test_unwritable_cache_builds_for_the_process(cache):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    os.makedirs(compiled.cache_dir())
    os.chmod(compiled.cache_dir(), 0o500)
    try:
        F, h, *_ = _model()
        assert isinstance(compiled.record_loop(F, h, 2, 1, 3, 100, False), compiled._Loop)
    finally:
        os.chmod(compiled.cache_dir(), 0o700)
