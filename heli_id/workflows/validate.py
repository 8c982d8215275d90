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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.fitting.greybox.problem import GreyBoxProblem, GreyBoxRecord
from heli_id.fitting.greybox.engine import fit_greybox
from heli_id.fitting.residuals import Trace, check_simulation, fit_percent
from heli_id.fitting.validation_records import validation_record
from heli_id.io.load import load_records
from heli_id.models import ce150
from heli_id.report.figures import Figure, simulation_figures
from heli_id.models.rig import load_rig

TYPICAL_HINT = "use --typical"      # how the commands ask for the typical values

SETUPS = {(0, 1): "standard", (0,): "azimuth-fixed", (1,): "elevation-fixed"}


@dataclass
class Validation:
    """Fit % per output of the model simulated on a record, with the residual tests."""

    diagnostics: dict[str, Any]
    figures: list[Figure]
    warnings: list[str]
    inputs: list[dict[str, str]]
    command: str
    notes: list[str] = field(default_factory=list)
    paired: bool = False         # figures come in pairs: each trace, then its error

    def document(self):
        from heli_id.report.document import Document, diagnostic_rows

        d = self.diagnostics
        if "fit_percent_by_model" in d:
            fits = [f"{m}: " + ", ".join(f"{k} {v:.2f} %" for k, v in f.items())
                    for m, f in d["fit_percent_by_model"].items()]
        else:
            from heli_id.fitting.validation_records import validation_lines

            fits = validation_lines(d.get("validation") or [])
        return Document(f"heli-id validate — {self.inputs[1]['path']}",
                        [("Fit of the model", fits), ("Diagnostics", diagnostic_rows(d)),
                         ("Warnings", self.warnings), ("Notes", self.notes),
                         ("Inputs", [f"{i['path']}  sha256 {i['sha256']}" for i in self.inputs]),
                         ("Reproduce with", [self.command] if self.command else [])],
                        self.figures, per_page=2 if self.paired else 3)


def _initial_state(Y, outs, vals, u1, u2, config):
    """The state at the first sample (angles from the outputs, lags settled at the first
    commands) and which initial states are estimated: the angles and rates of the measured
    axes, and the motor-lag states (not measured: a record rarely starts settled)."""
    angles = {}
    names = []
    if 0 in outs:
        angles["elev"] = (Y[0, outs.index(0)] - vals["y_elev0"]) / vals["k_elev"]
        names += ["elev", "elev_rate"]
    if 1 in outs:
        angles["azim"] = (Y[0, outs.index(1)] - vals["y_azim0"]) / vals["k_azim"]
        names += ["azim", "azim_rate"]
    x0 = ce150.state(**angles, u1=float(u1[0]), u2=float(u2[0]))
    if 0 in outs or not config.fix_azim and not config.fix_elev:
        names += list(ce150.LAG_STATES["u1"][: config.n1])
    if 1 in outs:
        names += list(ce150.LAG_STATES["u2"][: config.n2]) + ["r"]
    return x0, ce150.free_states(*names)


def read_log(data_path: str, columns=None, var=None, window=(None, None)) -> list:
    """The records of a log, each cut to ``window`` (--t-start, --t-end [s]) when given."""
    return [r.window(*window) for r in load_records(data_path, columns=columns, var=var)]


def validate(rig_path: str, data_path: str, *, setup: str = "auto", typical: bool = False,
             command: str | None = None, columns=None, var=None,
             window=(None, None), record=None) -> Validation:
    """The CE150 model of ``rig_path`` on the first record of ``data_path`` (or on
    ``record``, already read and cut)."""
    from heli_id.io.params import read_params
    from heli_id.models.rig import not_a_ce150_file

    what = not_a_ce150_file(read_params(rig_path), rig_path)
    if what:
        raise InputError(what)
    (rec,) = [record] if record is not None else read_log(data_path, columns, var, window)[:1]
    t = rec.uniform_time()
    outs = [i for i, n in enumerate(ce150.OUTPUTS) if rec.has(n)]
    if not outs:
        raise InputError(f"{rec.label}: needs y_elev and/or y_azim to compare with the model")
    setup = SETUPS[tuple(outs)] if setup == "auto" else setup
    m = load_rig(rig_path, setup, typical, TYPICAL_HINT)
    vals = ce150.complete(m.values)
    u1 = rec.signal_or_level("u1", 0.0 if setup == "elevation-fixed" else None)
    u2 = rec.signal_or_level("u2", 0.0)
    Y = np.column_stack([rec.signal(ce150.OUTPUTS[i]) for i in outs])
    x0, free = _initial_state(Y, outs, vals, u1, u2, m.config)
    # outputs weighted by their spread so that both count
    w = 1.0 / np.maximum(Y.std(axis=0), 1e-9)
    prob = GreyBoxProblem(ce150.ode(m.config), ce150.output(m.config, tuple(outs)), ce150.PARAMS,
                          vals, [], ce150.UNITS,
                          [GreyBoxRecord(t, np.column_stack([u1, u2]), Y, x0, free, rec.label)],
                          state_names=ce150.STATES, state_units=ce150.STATE_UNITS,
                          output_weights=w)
    g = fit_greybox(prob, shooting="single", restarts=0)
    if not np.all(np.isfinite(g.predictions[0])):
        raise FitError(f"validate: the model diverges on {rec.label}")
    figs, diags, warns = [], {"fit_percent": {}, "rmse": {}, "setup": setup,
                              "fit_percent_kind": "simulation"}, []
    for j, i in enumerate(outs):
        name = ce150.OUTPUTS[i]
        u = u1 if i == 0 else (u2 if np.ptp(u2) else u1)
        traces = [Trace(t, Y[:, j], g.predictions[0][:, j], u, rec.label)]
        check = check_simulation(traces)
        figs += simulation_figures(name, traces, check, name, "MU", "u1" if i == 0 else "u2")
        warns += [f"{name}: {x}" for x in check.warnings]
        cd = check.diagnostics()
        diags["fit_percent"][name] = cd["fit_percent"]
        diags["rmse"][name] = float(np.sqrt(np.mean((Y[:, j] - g.predictions[0][:, j]) ** 2)))
        diags[f"{name}_whiteness_p"] = cd["residual_whiteness_p"]
        if "input_residual_p" in cd:
            diags[f"{name}_input_residual_p"] = cd["input_residual_p"]
    diags["x0"] = dict(zip(ce150.STATES, g.x0[0].tolist()))
    diags["validation"] = [validation_record(
        file=rec.label, t=t, y={ce150.OUTPUTS[i]: Y[:, j] for j, i in enumerate(outs)},
        yhat={ce150.OUTPUTS[i]: g.predictions[0][:, j] for j, i in enumerate(outs)},
        x0="estimate", single=False,
        units={ce150.OUTPUTS[i]: rec.unit(ce150.OUTPUTS[i]) for i in outs}).to_json()]
    if m.filled:
        from heli_id.models.rig import typical_text

        warns.append(typical_text(m))
    inputs = []
    for p in (rig_path, data_path):
        with open(p, "rb") as fh:
            inputs.append({"path": p, "sha256": hashlib.sha256(fh.read()).hexdigest()})
    from heli_id.workflows.runner import json_safe

    return Validation(json_safe(diags), figs, warns, inputs, command or "")


# ------------------------------------------------------------------ model files
def model_and_values(rig_path: str, model_spec: str):
    """A model file and its parameter values from a parameter file (``fit greybox -o``); a
    parameter the file lacks is refused (fixed ones take the model file's value)."""
    from heli_id.io.params import read_params
    from heli_id.models.modelfile import parameter_values

    from heli_id.models.modelfile import model_for

    model = model_for(model_spec)
    values, missing = parameter_values(model, read_params(rig_path))
    if missing:
        raise InputError(f"{rig_path}: lacks the parameters {', '.join(missing)} of the model "
                         f"{model.path} (fit them: heli-id fit greybox DATA --model "
                         f"{model_spec} -o model.toml, then validate model.toml)")
    return model, values


def file_hashes(*paths):
    out = []
    for p in paths:
        with open(p, "rb") as fh:
            out.append({"path": p, "sha256": hashlib.sha256(fh.read()).hexdigest()})
    return out


def fitted_x0(rig_path: str) -> str | None:
    """The --x0 the parameter file's grey-box fit used (its provenance), if it says."""
    from heli_id.io.params import read_params

    for p in reversed(read_params(rig_path).provenance):
        x0 = (p.get("options") or {}).get("x0")
        if p.get("experiment") == "greybox" and x0 in ("zero", "estimate", "data"):
            return x0
    return None


def validate_model(rig_path: str, data_path: str | None, model_spec: str, *,
                   x0: str | None = None, command: str | None = None, columns=None, var=None,
                   window=(None, None), records=None) -> Validation:
    """A model file with the values of ``rig_path`` simulated on a record's inputs (or on
    ``records``, already read and cut); initial states per ``x0`` as in ``fit greybox``, or
    ``fit``: the fit's own (``[matrices.x0]``, held); by default as the file's fit treated
    them: fit % per output (all records together, and one validation record each), residual
    tests, plots."""
    from heli_id.fitting.greybox.modelfile import simulate_model
    from heli_id.models.modelfile import prepare
    from heli_id.workflows.runner import json_safe

    model, values = model_and_values(rig_path, model_spec)
    notes = []
    if x0 is None:
        fitted = fitted_x0(rig_path)
        x0 = fitted or "estimate"
        notes.append(f"initial states: --x0 {x0}, as " + (f"the fit of {rig_path} took them"
                                                          if fitted else "by default"))
    recs = records if records is not None else read_log(data_path, columns, var, window)
    preps = prepare(model, recs, "zero" if x0 == "fit" else x0, "a validation",
                    p=[values[k] for k in model.parameters])
    if x0 == "fit":
        start = fitted_state(rig_path, model)
        preps = [p._replace(x0=start, free=[False] * len(start)) for p in preps]
    try:                          # an estimate starts from the fit's own state too
        stored = [fitted_state(rig_path, model)]
    except InputError:
        stored = []
    g = simulate_model(model, values, preps, candidates=stored)
    figs, warns = [], []
    diags = {"fit_percent": {}, "rmse": {}, "fit_percent_kind": "simulation", "x0": x0,
             "model": {"path": model.path, "sha256": model.sha256}}
    for j, name in enumerate(model.outputs):
        traces = [Trace(p.t, p.Y[:, j], yp[:, j], p.U[:, 0] if p.U.shape[1] else None, p.label)
                  for p, yp in zip(preps, g.predictions)]
        check = check_simulation(traces)
        unit = recs[0].unit(name)
        figs += simulation_figures(name, traces, check, name, unit,
                                   model.inputs[0] if model.inputs else "input")
        warns += [f"{name}: {w}" for w in check.warnings]
        ys, yh = (np.concatenate([getattr(tr, a) for tr in traces]) for a in ("y", "yhat"))
        diags["fit_percent"][name] = fit_percent(ys, yh)
        diags["rmse"][name] = float(np.sqrt(np.mean((ys - yh) ** 2)))
        diags.setdefault("units", {})[name] = unit
    diags["initial_states"] = [dict(zip(model.states, map(float, x))) for x in g.x0]
    diags["validation"] = [validation_record(
        file=p.label, t=p.t, y={o: p.Y[:, j] for j, o in enumerate(model.outputs)},
        yhat={o: yp[:, j] for j, o in enumerate(model.outputs)}, x0=x0, single=False,
        units=diags.get("units")).to_json() for p, yp in zip(preps, g.predictions)]
    inputs = file_hashes(rig_path, *sorted({r.path for r in recs})) + (
        [] if model.path.startswith(_bundled_dir()) else file_hashes(model.path))
    return Validation(json_safe(diags), figs, warns, inputs, command or "", notes)


def fitted_state(rig_path: str, model) -> np.ndarray:
    """The initial state the file's fit estimated (``[matrices.x0]``), for ``--x0 fit``."""
    from heli_id.io.params import read_params

    x0 = read_params(rig_path).matrices.get("x0") or {}
    v = np.asarray(x0.get("value", []), float).ravel()
    if v.size != len(model.states):
        raise InputError(f"{rig_path}: --x0 fit needs the fitted initial state of the model's "
                         f"{len(model.states)} states ([matrices.x0]); the file holds "
                         f"{v.size} values (fit it again with this version of heli-id)")
    return v


def _bundled_dir() -> str:
    import os

    from heli_id.models.modelfile import bundled_path

    return os.path.dirname(bundled_path("ce150"))


# ------------------------------------------------------------------ closed loop
def log_on_grid(rec, loops, resample: bool):
    """(t, signals) of the log, on the controller's grid when ``resample``."""
    t = rec.uniform_time(20, "a closed-loop comparison")
    sig = {k: rec.signal(k) for k in rec.columns if k != "t"}
    Ts = loops[0].Ts
    if resample and abs(Ts - (t[1] - t[0])) > 1e-9:
        tn = t[0] + Ts * np.arange(int(np.floor((t[-1] - t[0]) / Ts + 1e-9)) + 1)
        sig = {k: np.interp(tn, t, v) for k, v in sig.items()}
        t = tn
    return t, sig


def setup_for_loops(loops) -> str:
    outs = {lp.output for lp in loops} | {lp.input for lp in loops}
    if {"y_elev", "y_azim"} & outs == {"y_elev", "y_azim"} or {"u1", "u2"} <= outs:
        return "standard"
    return "elevation-fixed" if outs & {"y_azim", "u2"} else "azimuth-fixed"


def loop_plants(rig_path, loops, t, sig, linear: bool, compare, typical, model_spec):
    """(label, plant) of every model to put in the loop: the main one first (the CE150's
    nonlinear model, or the model file's), then its linearisation and the compared files."""
    from heli_id.simulation.plants import (CE150Plant, ModelFilePlant, linearised_ce150,
                                           transfer_function_plant)

    dt = float(t[1] - t[0])
    if model_spec:
        if linear:
            raise InputError("--linear linearises the CE150 model: not with --model (compare a "
                             "fit tf model with --compare instead)")
        model, values = model_and_values(rig_path, model_spec)
        plants, setup, filled = [(f"model {model_spec}", ModelFilePlant(model, values, dt))], \
            None, []
    else:
        rig = load_rig(rig_path, setup_for_loops(loops), typical, TYPICAL_HINT)
        plants, setup, filled = [("nonlinear model", CE150Plant(rig, dt))], rig.setup, rig.filled
        if linear:
            u1 = float(np.mean(sig["u1"])) if "u1" in sig else 0.0
            plants.append((f"linearised at u1 = {u1:.3g} MU", linearised_ce150(rig, u1, dt)))
    for path in compare or ():
        plants.append((f"model {path}", transfer_function_plant(path, dt)))
    return plants, setup, filled


def validate_closed_loop(rig_path: str, data_path: str, controller: str, *, linear: bool = False,
                         compare=(), resample: bool = False, typical: bool = False,
                         command: str | None = None, columns=None, var=None,
                         model: str | None = None, window=(None, None)) -> Validation:
    """The identified models in the loop with the log's controller, on the log's references:
    fit % of every loop's output and input against the log (manual 3.11.2, 5.1.3)."""
    from heli_id.simulation.control import check_loops, closed_loop, load_controller
    from heli_id.report.figures import Figure, Series

    loops = load_controller(controller)
    (rec,) = read_log(data_path, columns, var, window)[:1]
    t, sig = log_on_grid(rec, loops, resample)
    plants, setup, filled = loop_plants(rig_path, loops, t, sig, linear, compare, typical, model)
    fits, figs, warns, diags = {}, [], [], {}
    runs = {}
    for label, plant in plants:
        check_loops(loops, plant, list(sig), float(t[1] - t[0]), rec.label)
        out = closed_loop(plant, loops, t, sig)
        if not all(np.all(np.isfinite(v)) for v in out.values()):
            raise FitError(f"validate: the {label} diverges in the loop on {rec.label}")
        runs[label] = out
        fits[label] = {name: fit_percent(sig[name], out[name])
                       for lp in loops for name in (lp.output, lp.input) if name in sig}
    first = next(iter(fits))
    diags["fit_percent"] = fits[first]
    diags["fit_percent_kind"] = "closed-loop simulation on the logged references"
    diags["fit_percent_by_model"] = fits
    if setup:
        diags["setup"] = setup
    for lp in loops:
        for name, what in ((lp.output, "output"), (lp.input, "input")):
            series = [Series(t, sig[lp.reference], "reference", "dashed", color="C0")] \
                if what == "output" else []
            series += [Series(t, sig[name], "logged", color="C1")] if name in sig else []
            series += [Series(t, runs[m][name], f"{m} ({fits[m].get(name, float('nan')):.1f} %)",
                              color=f"C{2 + k}") for k, m in enumerate(runs)]
            key = f"loop_{lp.name}_{what}".replace(" ", "_")
            figs.append(Figure(key, "t [s]", f"{name} [{rec.unit(name)}]", series,
                               caption=f"loop '{lp.name}': {what} {name}, logged and simulated"))
            if name in sig:             # under the trace: where the models part from the log
                figs.append(Figure(f"{key}_error", "t [s]",
                                   f"logged - simulated {name} [{rec.unit(name)}]",
                                   [Series(t, sig[name] - runs[m][name], m, color=f"C{2 + k}")
                                    for k, m in enumerate(runs)],
                                   caption=f"loop '{lp.name}': simulation error of {name}"))
    if filled:
        warns.append("typical values used for " + ", ".join(filled))
    inputs = file_hashes(rig_path, data_path, controller, *compare)
    from heli_id.workflows.runner import json_safe

    paired = all(lp.output in sig and lp.input in sig for lp in loops)
    return Validation(json_safe(diags), figs, warns, inputs, command or "", paired=paired)
