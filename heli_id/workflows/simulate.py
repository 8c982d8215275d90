"""``heli-id simulate`` on a file of inputs or references: the CE150 model open loop
(:func:`heli_id.models.rig.simulate_file`), a model file's open loop (``--model``), or either in
the loop with a controller file on a reference alone (a student tunes a PID against the
identified model before trying it on the rig)."""

from __future__ import annotations

import numpy as np

from heli_id.errors import InputError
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
    from heli_id.simulation.plants import ModelFilePlant
    from heli_id.workflows.validate import model_and_values

    model, values = model_and_values(rig_path, model_spec)
    (rec,) = load_records(inputs_path, columns=columns, var=var)[:1]
    t = rec.uniform_time(2, "a simulation")
    missing = [c for c in model.inputs if not rec.has(c)]
    if missing:
        raise InputError(f"{rec.label}: model {model.path} takes the input '{missing[0]}', "
                         f"which the file lacks (columns: {', '.join(rec.columns)})")
    U = np.column_stack([rec.signal(c) for c in model.inputs]) if model.inputs else \
        np.zeros((t.size, 0))
    plant = ModelFilePlant(model, values, float(t[1] - t[0]))
    x = plant.start(U[0], {})
    X, Y = np.zeros((t.size, x.size)), np.zeros((t.size, len(model.outputs)))
    for k in range(t.size):
        X[k], Y[k] = x, plant.output(x, U[k])
        if k + 1 < t.size:
            x = plant.step(x, U[k])
    if not np.all(np.isfinite(Y)):
        raise InputError(f"{model.path}: the model diverges on {rec.label} with the values of "
                         f"{rig_path}")
    units = {c: rec.unit(c) for c in model.inputs}
    units.update({s: u for s, u in zip(model.states, model.state_units) if u})
    out = {"t": t, **{c: U[:, i] for i, c in enumerate(model.inputs)},
           **{c: Y[:, j] for j, c in enumerate(model.outputs)}}
    out.update({s: X[:, i] for i, s in enumerate(model.states) if s not in out})
    units["t"] = "s"
    return {(f"{k} [{units[k]}]" if units.get(k, "1") not in ("1", "") else k): v
            for k, v in out.items()}


def stored_model_open_loop(path: str, inputs_path: str, *, columns=None,
                           var=None) -> dict[str, np.ndarray] | None:
    """A typed model kind's parameter file (today ``fit hw``'s, :mod:`heli_id.kinds.hw`)
    driven by the inputs of ``inputs_path`` from rest: t, inputs, output; None when the file
    is not of such a kind (the caller's other routes take it)."""
    from heli_id.io.params import read_params
    from heli_id.kinds.hw.model import KIND, HWModel

    ps = read_params(path)
    if not any(p.get("kind") == KIND or p.get("experiment") == KIND for p in ps.provenance):
        return None
    model = HWModel.from_params(ps if ps.sources else path)
    (rec,) = load_records(inputs_path, columns=columns, var=var)[:1]
    missing = [c for c in model.structure.inputs if not rec.has(c)]
    if missing:
        raise InputError(f"{rec.label}: the hw model of {path} takes the input '{missing[0]}', "
                         f"which the file lacks (columns: {', '.join(rec.columns)})")
    t = rec.uniform_time(3, "a simulation", any_rate=True)
    y = model.simulate(rec, "zero")
    units = {**model.units, "t": "s"}
    out = {"t": t, **{c: rec.signal(c) for c in model.structure.inputs}, **y}
    return {(f"{k} [{units[k]}]" if units.get(k, "1") not in ("1", "") else k): v
            for k, v in out.items()}
