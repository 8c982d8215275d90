"""``heli-id validate``: the merged model against a record it was not fitted to.

The record's inputs (t, u1[, u2]) drive the nonlinear model of the parameter file; its initial
state (angles, rates and the motor-lag states, which are not measured) is estimated — the only
free variables (CasADi grey-box). Reported per output: fit % of the simulation
(100·(1 − ‖y − ŷ‖/‖y − ȳ‖)), RMSE, and the residual whiteness and input cross-correlation
tests, with plots. The set-up follows from the outputs logged: both → standard position,
y_elev only → azimuth fixed, y_azim only → elevation fixed with the inclined azimuth.
"""

from __future__ import annotations

import hashlib

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import ExperimentResult
from heli_id.experiments.dynamic import check_uniform, fit_figures, input_signal
from heli_id.fitting.greybox import GreyBoxProblem, GreyBoxRecord, fit_greybox
from heli_id.io.params import ParameterSet
from heli_id.io.records import load_records
from heli_id.models import ce150
from heli_id.rigmodel import load_rig


def validate(rig_path: str, data_path: str, *, setup: str = "auto", typical: bool = False,
             command: str | None = None):
    from heli_id.runner import Outcome, json_safe

    (rec,) = load_records(data_path)[:1]
    t = check_uniform(rec)
    outs = [i for i, n in enumerate(ce150.OUTPUTS) if rec.has(n)]
    if not outs:
        raise InputError(f"{rec.label}: needs y_elev and/or y_azim to compare with the model")
    if setup == "auto":
        setup = {(0, 1): "standard", (0,): "azimuth-fixed", (1,): "elevation-fixed"}[tuple(outs)]
    m = load_rig(rig_path, setup, typical)
    vals = ce150.complete(m.values)
    u1 = input_signal(rec, "u1", 0.0 if setup == "elevation-fixed" else None)
    u2 = input_signal(rec, "u2", 0.0)
    U = np.column_stack([u1, u2])
    Y = np.column_stack([rec.signal(ce150.OUTPUTS[i]) for i in outs])
    x0 = np.zeros(len(ce150.STATES))
    free = [False] * len(ce150.STATES)
    if 0 in outs:
        x0[0] = (Y[0, outs.index(0)] - vals["y_elev0"]) / vals["k_elev"]
        free[0] = free[1] = True
    if 1 in outs:
        x0[2] = (Y[0, outs.index(1)] - vals["y_azim0"]) / vals["k_azim"]
        free[2] = free[3] = True
    x0[[4, 5, 8]] = u1[0]
    x0[[6, 7]] = u2[0]
    # the lag states are not measured: estimated too (a record rarely starts settled)
    if 0 in outs or setup == "standard":
        for i in (4, 5)[: m.config.n1]:
            free[i] = True
    if 1 in outs:
        for i in (6, 7)[: m.config.n2]:
            free[i] = True
        free[8] = True
    # outputs weighted by their spread so that both count
    w = 1.0 / np.maximum(Y.std(axis=0), 1e-9)
    prob = GreyBoxProblem(ce150.ode(m.config), ce150.output(m.config, tuple(outs)), ce150.PARAMS,
                          vals, [], ce150.UNITS,
                          [GreyBoxRecord(t, U, Y, x0, free, rec.label)],
                          state_names=ce150.STATES, state_units=ce150.STATE_UNITS,
                          output_weights=w)
    g = fit_greybox(prob, shooting="single", restarts=0)
    if not np.all(np.isfinite(g.predictions[0])):
        raise FitError(f"validate: the model diverges on {rec.label}")
    figs, diags, warns = [], {"fit_percent": {}, "rmse": {}, "setup": setup,
                              "fit_percent_kind": "simulation"}, []
    for j, i in enumerate(outs):
        name = ce150.OUTPUTS[i]
        f, d, wn = fit_figures(name, [(t, Y[:, j], g.predictions[0][:, j],
                                        u1 if i == 0 else (u2 if np.ptp(u2) else u1))],
                               name, "MU", ["u1" if i == 0 else "u2"], g.result)
        figs += f
        warns += [f"{name}: {x}" for x in wn]
        diags["fit_percent"][name] = d["fit_percent"]
        diags["rmse"][name] = float(np.sqrt(np.mean((Y[:, j] - g.predictions[0][:, j]) ** 2)))
        diags[f"{name}_whiteness_p"] = d["residual_whiteness_p"]
        if "input_residual_p" in d:
            diags[f"{name}_input_residual_p"] = d["input_residual_p"]
    diags["x0"] = dict(zip(ce150.STATES, g.x0[0].tolist()))
    if m.filled:
        warns.append("typical values used for " + ", ".join(m.filled))
    res = ExperimentResult("validate", {}, json_safe(diags), warnings=warns, figures=figs)
    digest = [hashlib.sha256(open(p, "rb").read()).hexdigest() for p in (rig_path, data_path)]
    prov = {"experiment": "validate",
            "inputs": [{"path": rig_path, "sha256": digest[0]},
                       {"path": data_path, "sha256": digest[1]}],
            "command": command or ""}
    return Outcome("validate", res, ParameterSet(rig_id=None, rig_kind="ce150"), [rec], prov)
