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

from heli_id.errors import InputError
from heli_id.io.plain import json_safe
from heli_id.kinds.base import Validation, as_params, file_hashes
from heli_id.kinds.rig.common import (RigRecords, estimated_run, not_a_rig_file,
                                      output_checks, validation_json)
from heli_id.models import ce150
from heli_id.models.rig import load_rig, simulated_units

SETUPS = {(0, 1): "standard", (0,): "azimuth-fixed", (1,): "elevation-fixed"}


def rig_file(path: str) -> str:
    """``path``, refused in one line when it is not a rig's parameter file."""
    from heli_id.io.params import read_params

    what = not_a_rig_file(read_params(path), path)
    if what:
        raise InputError(what)
    return path


def _initial_state(Y, outs, vals, u1, u2, config, mode: str = "estimate"):
    """The state at the first sample (angles from the outputs, lags settled at the first
    commands) and which initial states are estimated: the angles (``mode`` estimate; data:
    held at the measured first values) and rates of the measured axes, and the motor-lag
    states (not measured: a record rarely starts settled)."""
    angles = {}
    names = []
    if 0 in outs:
        angles["elev"] = (Y[0, outs.index(0)] - vals["y_elev0"]) / vals["k_elev"]
        names += ["elev", "elev_rate"]
    if 1 in outs:
        angles["azim"] = (Y[0, outs.index(1)] - vals["y_azim0"]) / vals["k_azim"]
        names += ["azim", "azim_rate"]
    x0 = ce150.state(**angles, u1=float(u1[0]), u2=float(u2[0]))
    if mode == "data":
        names = [n for n in names if n not in angles]
    if 0 in outs or not config.fix_azim and not config.fix_elev:
        names += list(ce150.LAG_STATES["u1"][: config.n1])
    if 1 in outs:
        names += list(ce150.LAG_STATES["u2"][: config.n2]) + ["r"]
    return x0, ce150.free_states(*names)


@dataclass(frozen=True, kw_only=True)
class RigFile(RigRecords):
    """A merged CE150 parameter file as a model (see the module's docstring)."""

    what = "the CE150 model"
    ce150_options = True
    x0_modes = ("estimate", "data")

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "RigFile":
        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: with --model the file's values go to that model (a "
                             "grey-box model, not the CE150's)")
        if params.rig_kind == "quanser" and cls is RigFile:
            from heli_id.kinds.rig.quanser import QuanserFile

            return QuanserFile.from_params(params)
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

    def validate_record(self, rec, *, setup: str = "auto", typical: bool = False,
                        command: str = "", typical_hint: str = "pass typical=True",
                        x0: str = "estimate") -> Validation:
        """The CE150 model on one record (cut already), its initial state by ``x0``."""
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
        start, free = _initial_state(Y, outs, vals, u1, u2, m.config, x0)
        pred, x_start = estimated_run(
            ce150.ode(m.config), ce150.output(m.config, tuple(outs)), ce150.PARAMS, vals,
            ce150.UNITS, t, np.column_stack([u1, u2]), Y, start, free, rec.label, ce150.STATES,
            ce150.STATE_UNITS)
        names = [ce150.OUTPUTS[i] for i in outs]
        diags = {"fit_percent": {}, "rmse": {}, "setup": setup, "fit_percent_kind": "simulation"}
        figs, warns = output_checks(
            diags, rec, t, names, Y, pred, "MU",
            {n: (u1, "u1") if i == 0 else ((u2 if np.ptp(u2) else u1), "u2")
             for n, i in zip(names, outs)})
        diags["x0"] = dict(zip(ce150.STATES, x_start.tolist()))
        diags["validation"] = [validation_json(rec, t, names, Y, pred, x0)]
        if m.filled:
            from heli_id.models.rig import typical_text

            warns.append(typical_text(m))
        return Validation(json_safe(diags), figs, warns, file_hashes(self.path, rec.path),
                          command)


MODEL = RigFile
