"""Standard errors of a grey-box fit over several outputs with different noise levels: one
residual variance per output (the sandwich of :func:`heli_id.solvers.uncertainty.
per_output_covariance`), not one pooled over the outputs. With --weights spread (the default)
the outputs' weighted noise levels differ, and a pooled variance gave the LAAS pitch's
parameters errors about 5x too large and the elevation's about 25 % too small."""

from __future__ import annotations

import numpy as np
import pytest

from heli_id.io.load import load_records
from heli_id.models.modelfile import model_for, prepare
from heli_id.solvers.greybox.modelfile import build_problem, fit_model, spread_weights
from heli_id.solvers.uncertainty import per_output_covariance
from heli_id.workflows.runner import run_experiment

from conftest import within
from test_greybox_carryover import TRUTH, flight

#: encoder noise per output [rad]: travel, elev, pitch
NOISE = np.array([0.0015, 0.004, 0.001])


def test_per_output_covariance_matches_the_spread_of_a_linear_fit():
    """Two outputs sharing three coefficients, noise 0.1 and 2.0: the reported errors are the
    scatter of the estimates over 2000 draws (a pooled variance is not)."""
    rng = np.random.default_rng(3)
    n = 200
    t = np.linspace(0, 1, n)
    X = np.empty((2 * n, 3))
    X[0::2] = np.column_stack([np.ones(n), t, 0 * t])       # output 0: a + b t
    X[1::2] = np.column_stack([0 * t, t, np.sin(6 * t)])    # output 1: b t + c sin 6t
    sig = np.tile([0.1, 2.0], n)
    est, se = [], []
    for _ in range(2000):
        y = X @ [1.0, 2.0, 3.0] + sig * rng.standard_normal(2 * n)
        th = np.linalg.lstsq(X, y, rcond=None)[0]
        est.append(th)
        se.append(np.sqrt(np.diag(per_output_covariance(X, y - X @ th, 2))))
    spread, reported = np.std(est, axis=0), np.sqrt(np.mean(np.square(se), axis=0))
    np.testing.assert_allclose(reported, spread, rtol=0.08)
    r = y - X @ th
    pooled = np.sqrt(np.diag(r @ r / (2 * n - 3) * np.linalg.inv(X.T @ X)))
    assert pooled[0] > 1.15 * spread[0] and pooled[2] < 0.85 * spread[2], (pooled, spread)


def _fit(path, weights="spread"):
    model = model_for("quanser-laas")
    values = {k: d.value for k, d in model.parameters.items()}
    preps = prepare(model, load_records(path), "zero", p=[values[k] for k in model.parameters])
    w = spread_weights(preps) if weights == "spread" else np.ones(len(model.outputs))
    prob = build_problem(model, preps, values, list(model.parameters), w)
    return fit_model(model, prob, starts=0).result, w


def test_errors_are_the_sandwich_of_the_true_noise_levels(tmp_path):
    """The LAAS truth on meas3b's inputs, noise 1.5 / 4 / 1 mrad, spread weights: each
    parameter's error is the linearised covariance of the estimator with the TRUE noise level
    of every output, (JᵀJ)⁻¹·JᵀΣJ·(JᵀJ)⁻¹, within 15 % (the noise levels are estimated from
    the residuals), for the pitch's and the elevation's parameters alike."""
    res, w = _fit(flight(tmp_path / "laas.csv", noise=NOISE))
    for k, v in TRUTH.items():
        i = res.names.index(k)
        assert within(res.values[i], v, res.stderr[i], rel=None if k == "ct" else 0.1), k
    J = res.jacobian
    Jinv = np.linalg.pinv(J)                      # (JᵀJ)⁻¹Jᵀ
    var = np.tile((NOISE * w) ** 2, J.shape[0] // 3)
    truth_se = np.sqrt(np.einsum("ij,j,ij->i", Jinv, var, Jinv))
    for k in ("at", "bt", "ae1", "be", "cl"):
        i = res.names.index(k)
        assert res.stderr[i] == pytest.approx(truth_se[i], rel=0.15), (k, res.stderr[i],
                                                                      truth_se[i])


@pytest.mark.slow
@pytest.mark.parametrize("weights", ["spread", "none"])
def test_errors_match_the_monte_carlo_spread(tmp_path, weights):
    """Ten records (seeds) of the same truth through the command: the scatter of each pitch and
    elevation parameter over them matches its published error (the root mean square over the
    seeds) within a factor of 2 (ten seeds tell a standard deviation to about ±25 %)."""
    est, se = [], []
    for seed in range(1, 11):
        data = flight(tmp_path / f"laas{seed}.csv", seed=seed, noise=NOISE)
        p = run_experiment("greybox", [data], options={
            "model": "quanser-laas", "x0": "zero", "weights": weights,
            "starts": 0}).result.parameters
        est.append([p[k].value for k in TRUTH])
        se.append([p[k].stderr for k in TRUTH])
    ratio = np.std(est, axis=0, ddof=1) / np.sqrt(np.mean(np.square(se), axis=0))
    for k in ("at", "bt", "ae1", "ae2", "be"):
        assert 0.5 < ratio[list(TRUTH).index(k)] < 2.0, (k, dict(zip(TRUTH, ratio.round(2))))
