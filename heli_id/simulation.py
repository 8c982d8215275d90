"""``heli-id simulate`` on a file of inputs or references: the CE150 model open loop
(:func:`heli_id.rigmodel.simulate_file`), or any identified model in the loop with a
controller file on a reference alone (a student tunes a PID against the identified model
before trying it on the rig)."""

from __future__ import annotations

import numpy as np

from heli_id.io.records import load_records


def closed_loop_file(rig_path: str, ref_path: str, controller: str, *, typical: bool = False,
                     resample: bool = False, columns=None, var=None) -> dict[str, np.ndarray]:
    """The loops of ``controller`` around the CE150 model of ``rig_path`` on the references
    of ``ref_path``: t, the references, the simulated inputs and outputs."""
    from heli_id.control import check_loops, closed_loop, load_controller
    from heli_id.plants import CE150Plant
    from heli_id.rigmodel import load_rig
    from heli_id.validation import log_on_grid, setup_for_loops

    loops = load_controller(controller)
    (rec,) = load_records(ref_path, columns=columns, var=var)[:1]
    t, sig = log_on_grid(rec, loops, resample)
    rig = load_rig(rig_path, setup_for_loops(loops), typical)
    plant = CE150Plant(rig, float(t[1] - t[0]))
    check_loops(loops, plant, list(sig), float(t[1] - t[0]), rec.label, require_outputs=False)
    out = closed_loop(plant, loops, t, sig)
    refs = {lp.reference: sig[lp.reference] for lp in loops}
    return {"t": t, **refs, **{k: out[k] for k in plant.inputs}, **{k: out[k] for k in
                                                                   plant.outputs}}
