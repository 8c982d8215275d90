"""What the rig files' stored models share (:mod:`heli_id.kinds.rig.model`, the CE150's;
:mod:`heli_id.kinds.rig.quanser`, the Quanser 3-DOF's): the refusal of another kind's file, the
simulation of a record from its estimated initial state and the per-output checks of it, and
:class:`RigRecords`, whose ``validate`` runs ``validate_record`` on each record."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.kinds.base import StoredModel, Validation, as_records, windowed
from heli_id.models.rig import not_a_ce150_file
from heli_id.report.figures import simulation_figures
from heli_id.solvers.greybox.engine import fit_greybox
from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
from heli_id.solvers.residuals import Trace, check_simulation
from heli_id.solvers.validation_records import validation_record

#: what a channel's model is, in the refusal of a model kind's file where a rig's is needed
CHANNEL = {"tf": "one channel's transfer function", "arx": "one channel's ARX model"}


def not_a_rig_file(params, path: str) -> str:
    """Why a parameter file cannot give the CE150 model, and what to do instead ("" when it
    can): a model kind's file (its kind as it records it), or another rig's (a Quanser file
    is :mod:`heli_id.kinds.rig.quanser`'s)."""
    from heli_id.kinds import kind_of, model_class

    kind = kind_of(params)
    if kind == "greybox":
        return (f"{path}: a fit greybox parameter file: validate and simulate take it with "
                "the model it records (or --model NAME|FILE, the one it was fitted with)")
    if kind != "rig":
        what = CHANNEL.get(kind) or model_class(kind).what
        loop = (f", or in the loop with heli-id validate RIG.toml LOG --controller PID.toml "
                f"--compare {path}") if kind in ("tf", "arx", "ss") else ""
        return (f"{path}: a fit {kind} parameter file ({what}, not a rig model): check it on "
                f"another record with heli-id validate {path} LOG{loop}")
    return not_a_ce150_file(params, path)


def estimated_run(f, h, param_names, vals, units, t, U, Y, x0, free, label, states,
                  state_units):
    """A model's simulation on one record with its initial state estimated (the states
    ``free`` marks, from ``x0``; the grey-box engine with no parameter free): the predicted
    outputs (N×ny) and the initial state."""
    # outputs weighted by their spread so that each counts
    w = 1.0 / np.maximum(Y.std(axis=0), 1e-9)
    prob = GreyBoxProblem(f, h, param_names, vals, [], units,
                          [GreyBoxRecord(t, U, Y, x0, free, label)],
                          state_names=states, state_units=state_units, output_weights=w)
    g = fit_greybox(prob, shooting="single", restarts=0)
    if not np.all(np.isfinite(g.predictions[0])):
        raise FitError(f"validate: the model diverges on {label}")
    return g.predictions[0], g.x0[0]


def output_checks(diags, rec, t, names, Y, pred, unit: str, inputs) -> tuple[list, list]:
    """Per output ``names[j]`` (measured ``Y[:, j]``, simulated ``pred[:, j]`` [``unit``]): fit
    %, RMSE and the residual tests into ``diags``; the figures and warnings. ``inputs``: per
    output, the input trace of its cross-correlation test and that input's name."""
    figs, warns = [], []
    for j, name in enumerate(names):
        u, uname = inputs[name]
        traces = [Trace(t, Y[:, j], pred[:, j], u, rec.label)]
        check = check_simulation(traces, unit=unit)
        figs += simulation_figures(name, traces, check, name, unit, uname)
        warns += [f"{name}: {x}" for x in check.warnings]
        cd = check.diagnostics()
        diags["fit_percent"][name] = cd["fit_percent"]
        diags["rmse"][name] = float(np.sqrt(np.mean((Y[:, j] - pred[:, j]) ** 2)))
        diags[f"{name}_whiteness_p"] = cd["residual_whiteness_p"]
        if "input_residual_p" in cd:
            diags[f"{name}_input_residual_p"] = cd["input_residual_p"]
    return figs, warns


def validation_json(rec, t, names, Y, pred, x0: str = "estimate") -> dict:
    """The validation record (``diagnostics.validation``) of one record's simulation, its
    initial state by ``x0`` (estimated; data: the measured angles held, the rest
    estimated)."""
    return validation_record(
        file=rec.label, t=t, y={n: Y[:, j] for j, n in enumerate(names)},
        yhat={n: pred[:, j] for j, n in enumerate(names)}, x0=x0, single=False,
        units={n: rec.unit(n) for n in names}).to_json()


@dataclass(frozen=True, kw_only=True)
class RigRecords(StoredModel):
    """A rig file's model validated record by record (``validate_record``, the kind's)."""

    kind = "rig"

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = "", setup: str = "auto", typical: bool = False,
                 typical_hint: str = "pass typical=True") -> Validation:
        """The model on each record, its initial state estimated (or, ``x0`` data, its
        angles held at the measured first values and the rest estimated): one
        :class:`Validation` listing every record's (the first record's diagnostics)."""
        records = as_records(records)
        if x0 not in (None, "estimate", "data"):
            raise InputError(f"validate: --x0 {x0}: {self.what}'s initial state is estimated "
                             "on the record (estimate), or its angles held at the measured "
                             "first values and the rest estimated (data)")
        outs = [self.validate_record(r, setup=setup, typical=typical, command=command,
                                     typical_hint=typical_hint, x0=x0 or "estimate")
                for r in windowed(records, *window)]
        first = outs[0]
        diags = dict(first.diagnostics)
        diags["validation"] = [v for o in outs for v in o.diagnostics["validation"]]
        return Validation(diags, [f for o in outs for f in o.figures],
                          [w for o in outs for w in o.warnings], first.inputs, command,
                          first.notes)
