"""A model file's grey-box problem for the engine (:mod:`heli_id.solvers.greybox.engine`), its
output weights, and a model simulated with fixed parameters on records: shared by
``fit greybox`` (:mod:`heli_id.kinds.greybox.experiment`) and by ``validate`` /
``simulate`` (:mod:`heli_id.workflows.validate`)."""

from __future__ import annotations

import numpy as np

from heli_id.errors import FitError


def build_problem(model, preps, values, fit, weights, upstream_se=None, substeps=None):
    """The engine's problem: the model's functions, the records, bounds and weights."""
    from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
    from heli_id.models.modelfile import check_finite, substeps_for

    p0 = np.array([values[k] for k in model.parameters])
    for pr in preps:
        check_finite(model, pr.x0, pr.U[0], p0, f"the start of {pr.label}")
    return GreyBoxProblem(
        model.f, model.h, model.param_names, dict(values), list(fit),
        {k: d.unit for k, d in model.parameters.items()},
        [GreyBoxRecord(p.t, p.U, p.Y, p.x0, p.free, p.label) for p in preps],
        lower={k: d.lower for k, d in model.parameters.items() if np.isfinite(d.lower)},
        upper={k: d.upper for k, d in model.parameters.items() if np.isfinite(d.upper)},
        state_names=model.states, state_units=model.state_units, output_names=model.outputs,
        x0_lower=np.array([b[0] for b in model.state_bounds], float),
        x0_upper=np.array([b[1] for b in model.state_bounds], float),
        output_weights=np.asarray(weights, float), upstream_se=dict(upstream_se or {}),
        substeps=substeps or substeps_for(model, preps, p0))


def fit_model(model, prob, **options):
    """:func:`heli_id.solvers.greybox.engine.fit_greybox` of a model file's problem; a model
    that stops being finite is refused in one line naming the file (and the function, the
    state or output, the variable and the time)."""
    from heli_id.errors import InputError
    from heli_id.solvers.greybox.engine import fit_greybox
    from heli_id.solvers.greybox.finite import ModelNotFinite

    try:
        return fit_greybox(prob, **options)
    except ModelNotFinite as e:
        raise InputError(f"{model.path}: {e}") from None


def spread_weights(preps) -> np.ndarray:
    spread = np.std(np.vstack([p.Y for p in preps]), axis=0)
    return 1.0 / np.maximum(spread, 1e-12)


def held_out_weights(prep) -> np.ndarray:
    """The output weights of a held-out record's initial-state estimate (``fit greybox
    --validate`` and ``heli-id validate`` alike): 1/standard deviation of each output over
    that record alone. Weighted so, the criterion Σ_i ‖ŷ_i − y_i‖²/(n·var y_i) is Σ_i (1 −
    fit_i/100)², the very fit % the record is scored by: the estimate serves the score. And
    it depends on the file and the parameters only, not on the record or the weights they
    were fitted with (the fit's spread, unit or noise weights; ``validate`` has only the
    file), so two parameter sets, or the two commands, score one record by one rule."""
    return spread_weights([prep])


def residual_weights(preps, predictions) -> np.ndarray:
    """1/σ per output from the simulation residuals (the noise levels' ML estimates)."""
    res = np.vstack([p.Y - yp for p, yp in zip(preps, predictions)])
    rms = np.sqrt(np.mean(res ** 2, axis=0))
    return 1.0 / np.maximum(rms, 1e-12 * np.max(rms) + 1e-300)


def best_start(prob, candidates) -> "GreyBoxProblem":
    """``prob`` with each record's free initial states started from the best of its own,
    zero, and ``candidates`` (full initial states, e.g. a fit's own): the lowest cost of the
    simulation from there. An estimate started there can only improve on every candidate
    (Levenberg–Marquardt never accepts a step that raises the cost), so an estimated initial
    state never loses to a fixed one on the same record."""
    from dataclasses import replace as _replace

    from heli_id.solvers.greybox.engine import Engine

    free = [np.asarray(r.x0_free, bool) for r in prob.records]
    if not any(f.any() for f in free):
        return prob
    eng = Engine(prob, 1)
    k = eng.n_params
    cands = [[np.asarray(r.x0, float) for r in prob.records],
             [np.zeros(len(r.x0)) for r in prob.records]]
    cands += [[np.where(f, np.asarray(c, float), r.x0) for r, f in zip(prob.records, free)]
              for c in candidates if c is not None and len(c) == len(prob.records[0].x0)]
    best, cost = cands[0], np.inf
    for c in cands:
        w = eng.start.copy()
        w[k:] = np.concatenate([x[f] for x, f in zip(c, free)])
        w[k:] = np.clip(w[k:], eng.lower[k:], eng.upper[k:])
        with np.errstate(all="ignore"):
            r = eng.residual(w)
            v = float(r @ r) if np.all(np.isfinite(r)) else np.inf
        if v < cost:
            best, cost = c, v
    return _replace(prob, records=[_replace(r, x0=x) for r, x in zip(prob.records, best)])


def simulate_model(model, values, preps, weights=None, candidates=()):
    """The model with fixed parameter values on records (free initial states estimated,
    started from the best of the record's own start, zero and ``candidates``:
    :func:`best_start`): a :class:`heli_id.solvers.greybox.engine.GreyBoxFit` whose
    predictions are the simulations."""
    prob = best_start(build_problem(model, preps, values, [], spread_weights(preps)
                                    if weights is None else weights), candidates)
    g = fit_model(model, prob, shooting="single", restarts=0)
    if not all(np.all(np.isfinite(y)) for y in g.predictions):
        raise FitError(f"the model {model.path} diverges on "
                       f"{', '.join(p.label for p in preps)}")
    return g
