"""``heli-id validate --controller``: identified models in the loop with a log's controller,
on the log's references (manual 3.11.2): the CE150's nonlinear model or a model file's, its
linearisation, and any parameter file of a linear kind beside them (``--compare``). Open-loop
validation is each kind's own (:mod:`heli_id.kinds`, :mod:`heli_id.workflows.validate_models`).
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.solvers.metrics import fit_percent
from heli_id.io.load import load_records
from heli_id.kinds.base import Validation, file_hashes
from heli_id.models.rig import load_rig

TYPICAL_HINT = "use --typical"      # how the commands ask for the typical values


def read_log(data_path: str, columns=None, var=None, window=(None, None)) -> list:
    """The records of a log, each cut to ``window`` (--t-start, --t-end [s]) when given."""
    return [r.window(*window) for r in load_records(data_path, columns=columns, var=var)]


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
    from heli_id.kinds import load
    from heli_id.kinds.greybox.model import GreyBoxModel
    from heli_id.simulation.plants import CE150Plant, ModelFilePlant, linearised_ce150, plant_of

    dt = float(t[1] - t[0])
    if model_spec:
        if linear:
            raise InputError("--linear linearises the CE150 model: not with --model (compare a "
                             "fit tf model with --compare instead)")
        if typical:
            raise InputError("--typical fills the CE150 model's missing parameters: not with "
                             "--model (the model file takes the file's values)")
        gb = GreyBoxModel.from_params(rig_path, model=model_spec)
        plants, setup, filled = [(f"model {model_spec}", ModelFilePlant(gb.model, gb.values,
                                                                        dt))], None, []
    else:
        from heli_id.kinds.rig.model import rig_file

        rig = load_rig(rig_file(rig_path), setup_for_loops(loops), typical, TYPICAL_HINT)
        plants, setup, filled = [("nonlinear model", CE150Plant(rig, dt))], rig.setup, rig.filled
        if linear:
            u1 = float(np.mean(sig["u1"])) if "u1" in sig else 0.0
            plants.append((f"linearised at u1 = {u1:.3g} MU", linearised_ce150(rig, u1, dt)))
    for path in compare or ():
        plants.append((f"model {path}", plant_of(load(path), dt)))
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
        check_loops(loops, plant, list(sig), float(t[1] - t[0]), rec.label,
                    model=label.replace("model ", "the model of ", 1) if label.startswith(
                        "model ") else f"the {label} of {rig_path}")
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
    from heli_id.io.plain import json_safe

    paired = all(lp.output in sig and lp.input in sig for lp in loops)
    return Validation(json_safe(diags), figs, warns, inputs, command or "", paired=paired)
