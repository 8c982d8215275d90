"""The stored rig model of a merged CE150 parameter file (``params merge``): :class:`RigFile`.

The CE150's nonlinear model (``spec/ce150.md``, :mod:`heli_id.models.ce150`) with the file's
values, driven by a record's inputs (t, u1[, u2]). Its initial state (angles, rates and the
motor-lag states, which are not measured) is estimated on each record — the only free
variables (CasADi grey-box). Reported per output: fit % of the simulation
(100·(1 − ‖y − ŷ‖/‖y − ȳ‖)), RMSE, and the residual whiteness and input cross-correlation
tests, with plots. The set-up follows from the outputs logged: both → standard position,
y_elev only → azimuth fixed, y_azim only → elevation fixed with the inclined azimuth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.solvers.greybox.engine import fit_greybox
from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
from heli_id.solvers.residuals import Trace, check_simulation
from heli_id.solvers.validation_records import validation_record
from heli_id.io.plain import json_safe
from heli_id.kinds.base import (StoredModel, Validation, as_params, as_records, file_hashes,
                                windowed)
from heli_id.models import ce150
from heli_id.models.rig import load_rig, not_a_ce150_file, simulated_units
from heli_id.report.figures import simulation_figures

SETUPS = {(0, 1): "standard", (0,): "azimuth-fixed", (1,): "elevation-fixed"}
#: what a channel's model is, in the refusal of a model kind's file where a rig's is needed
CHANNEL = {"tf": "one channel's transfer function", "arx": "one channel's ARX model"}


def not_a_rig_file(params, path: str) -> str:
    """Why a parameter file cannot give the CE150 model, and what to do instead ("" when it
    can): a model kind's file (its kind as it records it), or another rig's."""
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


def rig_file(path: str) -> str:
    """``path``, refused in one line when it is not a rig's parameter file."""
    from heli_id.io.params import read_params

    what = not_a_rig_file(read_params(path), path)
    if what:
        raise InputError(what)
    return path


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



@dataclass(frozen=True, kw_only=True)
class RigFile(StoredModel):
    """A merged CE150 parameter file as a model (see the module's docstring)."""

    kind = "rig"
    what = "the CE150 model"
    x0_modes = ("estimate",)

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "RigFile":
        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: with --model the file's values go to that model (a "
                             "grey-box model, not the CE150's)")
        what = not_a_rig_file(params, path)
        if what:
            raise InputError(what)
        return cls(path=path, params=params, inputs=ce150.INPUTS, outputs=ce150.OUTPUTS,
                   x0="estimate")

    def units(self) -> dict[str, str]:
        return simulated_units()

    def simulate(self, record, x0: str | None = None, *, setup: str = "standard",
                 typical: bool = False) -> dict[str, np.ndarray]:
        """The rig model on the record's inputs (t, u1[, u2]) from rest: outputs y_elev,
        y_azim and the states (:func:`heli_id.models.rig.simulate_record`)."""
        from heli_id.models.rig import simulate_record

        if x0 not in (None, "zero"):
            raise InputError(f"simulate: --x0 {x0}: the CE150 model is simulated from rest")
        return simulate_record(load_rig(self.path, setup, typical), record)

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = "", setup: str = "auto", typical: bool = False,
                 typical_hint: str = "pass typical=True") -> Validation:
        """The CE150 model on each record, its initial state estimated: one
        :class:`Validation` listing every record's (the first record's diagnostics)."""
        records = as_records(records)
        if x0 not in (None, "estimate"):
            raise InputError(f"validate: --x0 {x0}: the CE150 model's initial state is always "
                             "estimated on the record (--x0 goes with fit tf, arx, greybox, "
                             "ss files or --model)")
        outs = [self.validate_record(r, setup=setup, typical=typical, command=command,
                                     typical_hint=typical_hint)
                for r in windowed(records, *window)]
        first = outs[0]
        diags = dict(first.diagnostics)
        diags["validation"] = [v for o in outs for v in o.diagnostics["validation"]]
        return Validation(diags, [f for o in outs for f in o.figures],
                          [w for o in outs for w in o.warnings], first.inputs, command,
                          first.notes)

    def validate_record(self, rec, *, setup: str = "auto", typical: bool = False,
                        command: str = "", typical_hint: str = "pass typical=True"
                        ) -> Validation:
        """The CE150 model on one record (cut already)."""
        t = rec.uniform_time()
        outs = [i for i, n in enumerate(ce150.OUTPUTS) if rec.has(n)]
        if not outs:
            raise InputError(f"{rec.label}: needs y_elev and/or y_azim to compare with the "
                             "model")
        setup = SETUPS[tuple(outs)] if setup == "auto" else setup
        m = load_rig(self.path, setup, typical, typical_hint)
        vals = ce150.complete(m.values)
        u1 = rec.signal_or_level("u1", 0.0 if setup == "elevation-fixed" else None)
        u2 = rec.signal_or_level("u2", 0.0)
        Y = np.column_stack([rec.signal(ce150.OUTPUTS[i]) for i in outs])
        x0, free = _initial_state(Y, outs, vals, u1, u2, m.config)
        # outputs weighted by their spread so that both count
        w = 1.0 / np.maximum(Y.std(axis=0), 1e-9)
        prob = GreyBoxProblem(ce150.ode(m.config), ce150.output(m.config, tuple(outs)),
                              ce150.PARAMS, vals, [], ce150.UNITS,
                              [GreyBoxRecord(t, np.column_stack([u1, u2]), Y, x0, free,
                                             rec.label)],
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
            figs += simulation_figures(name, traces, check, name, "MU",
                                       "u1" if i == 0 else "u2")
            warns += [f"{name}: {x}" for x in check.warnings]
            cd = check.diagnostics()
            diags["fit_percent"][name] = cd["fit_percent"]
            diags["rmse"][name] = float(np.sqrt(np.mean((Y[:, j] - g.predictions[0][:, j])
                                                        ** 2)))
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
        return Validation(json_safe(diags), figs, warns, file_hashes(self.path, rec.path),
                          command)


MODEL = RigFile
