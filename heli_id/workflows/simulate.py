"""``heli-id simulate`` on a file of inputs or references: the CE150 model open loop
(:func:`heli_id.models.rig.simulate_file`), any model kind's file open loop (tf, arx, ss, hw,
greybox with ``--model``), or either in the loop with a controller file on a reference alone
(a student tunes a PID against the identified model before trying it on the rig). Every kind's
columns are keyed by name, their units beside them (:func:`units_of`)."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from heli_id.errors import InputError
from heli_id.io.load import load_records


def closed_loop_file(rig_path: str, ref_path: str, controller: str, *, typical: bool = False,
                     resample: bool = False, columns=None, var=None,
                     model: str | None = None) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The loops of ``controller`` around the model of ``rig_path`` (the CE150's, or the model
    file ``model`` with its values) on the references of ``ref_path``: (columns, units) of t,
    the references, the simulated inputs and outputs."""
    from heli_id.simulation.control import check_loops, closed_loop, load_controller
    from heli_id.workflows.validate import log_on_grid, loop_plants

    loops = load_controller(controller)
    (rec,) = load_records(ref_path, columns=columns, var=var)[:1]
    t, sig = log_on_grid(rec, loops, resample)
    ((_, plant),), _, _ = loop_plants(rig_path, loops, t, sig, False, (), typical, model)
    check_loops(loops, plant, list(sig), float(t[1] - t[0]), rec.label, require_outputs=False)
    out = closed_loop(plant, loops, t, sig)
    refs = {lp.reference: sig[lp.reference] for lp in loops}
    cols = {"t": t, **refs, **{k: out[k] for k in plant.inputs},
            **{k: out[k] for k in plant.outputs}}
    units = units_of(cols, rec)
    # a reference is compared with its loop's output (e = w − y): it is in the output's unit
    units.update({lp.reference: units[lp.output] for lp in loops if lp.output in units})
    return cols, units


def rig_open_loop(rig: str, inputs: str, setup: str, typical: bool, typical_hint: str,
                  **options) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The CE150 model of a rig file open loop on a file of inputs (``options``: those of
    :func:`heli_id.models.rig.simulate_file`): (columns, units); a simulation that leaves the
    floating-point range refused in one line (nothing to write)."""
    from heli_id.kinds.base import finite_simulation
    from heli_id.models import rig as rigmodel

    out = rigmodel.simulate_file(rigmodel.load_rig(rig, setup, typical, typical_hint), inputs,
                                 **options)
    finite_simulation(rig, inputs, out["t"], {k: v for k, v in out.items() if k != "t"})
    return out, rigmodel.simulated_units()


def stored_open_loop(path: str, inputs_path: str, *, model: str | None = None, columns=None,
                     var=None, rig_options: Mapping[str, bool] | None = None
                     ) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A model kind's file (tf, arx, ss, hw, greybox) driven by the inputs of ``inputs_path``,
    from rest where the kind has one (an ARX model starts from the record's samples):
    (columns, units) of t, the inputs, outputs (and states). ``rig_options``: the CE150
    model's options (option -> given), refused for this file (:func:`refuse_rig_options`)."""
    from heli_id import kinds

    stored = kinds.load(path, model=model)
    refuse_rig_options(path, stored, rig_options or {})
    (rec,) = load_records(inputs_path, columns=columns, var=var)[:1]
    measured = all(rec.has(o) for o in stored.outputs)     # else from rest: inputs only
    start = stored.open_loop_x0 if stored.open_loop_x0 in stored.x0_modes and measured \
        else None
    out = stored.simulate(rec, x0=start)
    t = out["t"]

    def at_t(c):                    # the inputs at the simulation's times (ARX: decimated)
        u = rec.signal(c)
        return u if u.size == t.size else np.interp(t, rec.signal("t"), u)
    cols = {"t": t, **{c: at_t(c) for c in stored.inputs if c not in out},
            **{k: v for k, v in out.items() if k != "t"}}
    return cols, units_of(cols, rec, stored.units())


def refuse_rig_options(path: str, stored, given: Mapping[str, bool]) -> None:
    """The CE150 model's options (``--setup``, ``--typical``, ``--noise``, …) given for
    another kind's file, which would ignore them: refused in one line naming them."""
    named = [k for k, on in given.items() if on]
    if named and not stored.ce150_options:
        what = f" (a fit {stored.kind} parameter file)" if stored.kind != "rig" else ""
        raise InputError(f"{path}: {', '.join(named)} {'is' if len(named) == 1 else 'are'} for "
                         f"rig files (the CE150's model), not {stored.what}{what}")


#: why each open-loop option of the CE150 model means nothing in the loop with a controller
IN_LOOP = {"--setup": "the CE150's configuration follows the controller's loops",
           "--noise": "the loop runs the model without the sensor model",
           "--seed": "--seed seeds --noise",
           "--from-equilibrium": "the loop starts the model settled at its first input"}


def given_options(**values) -> dict[str, bool]:
    """``--option`` -> whether the keyword was given (not None, whatever its value)."""
    return {"--" + k.replace("_", "-"): v is not None for k, v in values.items()}


def refuse_in_loop(given: Mapping[str, bool]) -> None:
    """The CE150 model's open-loop options (``--setup``, ``--noise``, ``--seed``,
    ``--from-equilibrium``) given with ``--controller``, which would ignore them: refused in
    one line saying why."""
    named = [k for k, on in given.items() if on]
    if named:
        raise InputError(f"{', '.join(named)}: for an open-loop simulation, not with "
                         f"--controller ({'; '.join(IN_LOOP[k] for k in named)})")


def units_of(columns, rec, known: Mapping[str, str] | None = None) -> dict[str, str]:
    """Each simulated column's unit: ``known`` (a model file's states), else the record's or
    the interface's for its name ('1' when neither says); ``t`` in s."""
    known = dict(known or {})
    return {c: "s" if c == "t" else known.get(c) or rec.unit(c) for c in columns}
