"""``heli-id simulate`` on a file of inputs or references: the CE150 model open loop
(:func:`heli_id.models.rig.simulate_file`), a model file's open loop (``--model``), or either in
the loop with a controller file on a reference alone (a student tunes a PID against the
identified model before trying it on the rig)."""

from __future__ import annotations

import numpy as np

from heli_id.io.load import load_records


def closed_loop_file(rig_path: str, ref_path: str, controller: str, *, typical: bool = False,
                     resample: bool = False, columns=None, var=None,
                     model: str | None = None) -> dict[str, np.ndarray]:
    """The loops of ``controller`` around the model of ``rig_path`` (the CE150's, or the model
    file ``model`` with its values) on the references of ``ref_path``: t, the references, the
    simulated inputs and outputs."""
    from heli_id.simulation.control import check_loops, closed_loop, load_controller
    from heli_id.workflows.validate import log_on_grid, loop_plants

    loops = load_controller(controller)
    (rec,) = load_records(ref_path, columns=columns, var=var)[:1]
    t, sig = log_on_grid(rec, loops, resample)
    ((_, plant),), _, _ = loop_plants(rig_path, loops, t, sig, False, (), typical, model)
    check_loops(loops, plant, list(sig), float(t[1] - t[0]), rec.label, require_outputs=False)
    out = closed_loop(plant, loops, t, sig)
    refs = {lp.reference: sig[lp.reference] for lp in loops}
    return {"t": t, **refs, **{k: out[k] for k in plant.inputs}, **{k: out[k] for k in
                                                                   plant.outputs}}


def model_file_open_loop(rig_path: str, inputs_path: str, model_spec: str, *, columns=None,
                         var=None) -> dict[str, np.ndarray]:
    """A model file with the values of ``rig_path`` driven by the inputs of ``inputs_path``
    (columns named as the model's INPUTS), from rest: t, inputs, outputs and states."""
    from heli_id.kinds.greybox.model import GreyBoxModel

    stored = GreyBoxModel.from_params(rig_path, model=model_spec)
    (rec,) = load_records(inputs_path, columns=columns, var=var)[:1]
    return with_units(stored.simulate(rec, x0="zero"), rec, stored)


def with_units(out: dict[str, np.ndarray], rec, stored) -> dict[str, np.ndarray]:
    """A simulation's columns named with their units where known (the inputs' from the
    record, a model file's states' from the file): ``name [unit]``."""
    units = {c: rec.unit(c) for c in (*stored.inputs, *stored.outputs) if rec.has(c)}
    units.update(stored.units())
    units["t"] = "s"
    out = {"t": out["t"], **{c: rec.signal(c) for c in stored.inputs if c not in out},
           **{k: v for k, v in out.items() if k != "t"}}
    return {(f"{k} [{units[k]}]" if units.get(k, "1") not in ("1", "") else k): v
            for k, v in out.items()}
