"""A grey-box parameter at its bound is said so by one rule, whether the solver stopped exactly
on the bound (a window of the CTU log: ct = 0) or its optimum lies a hair inside (the whole
log: ct = 0.00018 ± 0.018 1/s over its bound 0, which the solver's test, relative to the
value, could not see): a least-squares problem whose solution is known exactly."""

from __future__ import annotations

import numpy as np

from heli_id.kinds.greybox.experiment import bound_warnings
from heli_id.solvers.result import build_result


def _fit_with(c_over_se: float, at_bound=()):
    """y = 2·x1 + c·x2 + e with e orthogonal to x1, x2: the least-squares solution is exactly
    (2, c); c set to ``c_over_se`` of its own standard error."""
    rng = np.random.default_rng(7)
    X = rng.standard_normal((400, 2))
    e = rng.standard_normal(400) * 0.1
    e -= X @ np.linalg.lstsq(X, e, rcond=None)[0]
    se_c = np.sqrt(e @ e / (400 - 2) * np.linalg.inv(X.T @ X)[1, 1])
    truth = np.array([2.0, c_over_se * se_c])
    y = X @ truth + e
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    res = build_result(["a", "c"], ["1", "1"], beta, y - X @ beta, X, method="lstsq",
                       at_bound=at_bound)
    assert np.allclose(beta, truth, rtol=1e-9, atol=1e-12)
    assert abs(res.stderr[1] - se_c) <= 1e-9 * se_c
    return res


def test_a_value_a_hair_over_its_bound_is_at_it():
    (w,) = bound_warnings({"c": 0.0, "a": 0.0}, {}, _fit_with(0.01))
    assert w.startswith("c at its bound (c: within a tenth of its standard error)")


def test_the_solver_s_own_verdict_is_kept_and_a_clear_value_is_not_flagged():
    # half a standard error off its bound: only the solver's own verdict can flag it
    (w,) = bound_warnings({"c": 0.0}, {}, _fit_with(0.5, at_bound=["c"]))
    assert w.startswith("c at its bound (c: the fit stopped on it)")
    assert bound_warnings({"c": 0.0}, {}, _fit_with(0.5)) == []
    assert bound_warnings({}, {"c": 0.0}, _fit_with(-0.05))[0].startswith("c at its bound")
