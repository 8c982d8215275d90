"""A grey-box model on a held-out record, by one rule for ``fit greybox --validate`` and
``heli-id validate`` of its parameter file.

A record is scored the way the model was fitted: a simulation fit (no ``--horizon``) is
simulated over the whole record, its initial states by ``--x0`` (zero, estimate, data as in
the fit; fit: the estimation record's fitted state, held); a horizon fit (``--horizon S``) is
scored by its S-second predictions, the record cut into pieces that long, each started from
its own estimated state, as the fit scored its own record. That is MATLAB ``compare``'s rule
with a prediction horizon (``compare(data, sys, k)`` scores the k-step predictions): the fit %
of a closed-loop log of an unstable axis says how the model predicts over the horizon it was
fitted for; a free run of such a log only measures how far the loop's disturbances carry it
(an open-loop simulation of the Quanser lab's flight scores below −1000 %). The kind of fit %
is said with every record (``fit_percent_kind``); a parameter file records its fit's horizon
(the provenance's ``options.horizon``), which ``heli-id validate`` reads.

Each record's initial states are estimated with the outputs weighted by that record's own
spread (:func:`heli_id.solvers.greybox.modelfile.held_out_weights`), whatever the fit's
weights were.
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import InputError
from heli_id.solvers.greybox.modelfile import held_out_weights, simulate_model
from heli_id.solvers.validation_records import validation_record


def percent_kind(horizon: float | None) -> str:
    """What a fit % is of: ``simulation``, or the horizon's predictions."""
    if horizon is None:
        return "simulation"
    return f"{horizon:g} s predictions, each piece from its own estimated state"


def check_horizon_x0(mode: str, horizon: float | None, option: str, where: str) -> None:
    """A horizon's pieces start from their own estimated states: another initial-state
    rule (``option`` as the command names it) is refused in one line."""
    if horizon is not None and mode != "estimate":
        raise InputError(f"{where}: {option} {mode} and a {horizon:g} s horizon (--horizon): "
                         "every piece of the record starts from its own estimated state "
                         f"(give {option} estimate, or none)")


def horizon_pieces(model, preps, values, horizon: float):
    """Each record cut into pieces of ``horizon`` seconds (a last piece shorter than half of
    one joins the one before), every piece with all its initial states estimated, started
    from the data: measured states from the outputs, their rates from a local derivative
    (zero where the data say nothing). Returns the pieces and, per record, their count."""
    from heli_id.solvers.greybox.problem import GreyBoxRecord
    from heli_id.solvers.greybox.shooting import data_states

    if not (horizon > 0 and np.isfinite(horizon)):
        raise InputError(f"greybox: --horizon {horizon:g} s: give a positive duration")
    p = np.array([values[k] for k in model.parameters])
    pieces, counts = [], []
    for pr in preps:
        dt = float(pr.t[1] - pr.t[0])
        m = int(round(horizon / dt))
        if m < 10:
            raise InputError(f"greybox: --horizon {horizon:g} s is {m} samples of {pr.label} "
                             f"(sampled every {dt:g} s): give at least {10 * dt:g} s")
        n = pr.t.size
        if m > n:
            raise InputError(f"greybox: --horizon {horizon:g} s is longer than {pr.label} "
                             f"({n * dt:g} s)")
        starts = list(range(0, n, m))
        if len(starts) > 1 and n - starts[-1] < m // 2:
            starts.pop()                         # a short last piece joins the one before
        Xd = data_states(model.f, model.h, GreyBoxRecord(pr.t, pr.U, pr.Y, pr.x0, pr.free),
                         p, int(np.clip(m // 5, 5, 51)) | 1)
        for k, a in enumerate(starts):
            b = starts[k + 1] if k + 1 < len(starts) else n
            x0 = np.where(np.isfinite(Xd[a]), Xd[a], 0.0)
            pieces.append(pr._replace(t=pr.t[a:b], U=pr.U[a:b], Y=pr.Y[a:b], x0=x0,
                                      free=[True] * len(x0),
                                      label=f"{pr.label} [{pr.t[a]:.4g} s, {pr.t[b - 1]:.4g} s]"))
        counts.append(len(starts))
    return pieces, counts


def joined(counts, arrays) -> list[np.ndarray]:
    """The pieces' predictions put back together, one array per record."""
    out, k = [], 0
    for c in counts:
        out.append(np.vstack(arrays[k:k + c]))
        k += c
    return out


def validate_greybox_record(model, values, vrec, mode: str, x0_fit,
                            horizon: float | None = None):
    """The model with ``values`` on one validation record (the module's rule): initial
    states by ``mode`` (zero, estimate, data as in the fit; fit: ``x0_fit``, held; an
    estimate started from the best of the record's own start, zero and ``x0_fit``), or with
    a ``horizon`` [s] its predictions piece by piece. Returns its ValidationRecord and
    (prep, ŷ, the record's first initial state)."""
    from heli_id.models.modelfile import prepare

    p = [values[k] for k in model.parameters]
    (prep,) = prepare(model, [vrec], "zero" if mode == "fit" else mode, "a validation", p=p)
    if mode == "fit":
        if x0_fit is None or len(x0_fit) != len(model.states):
            raise InputError(f"greybox: --x0 fit needs the fitted initial state of the model "
                             f"{model.path}'s {len(model.states)} states")
        prep = prep._replace(x0=np.asarray(x0_fit, float), free=[False] * len(model.states))
    weights = held_out_weights(prep)
    if horizon is None:
        g = simulate_model(model, values, [prep], weights,
                           [] if x0_fit is None else [np.asarray(x0_fit, float)])
        yp = g.predictions[0]
    else:                      # the same predictions as the fit's: piece by piece
        pieces, counts = horizon_pieces(model, [prep], values, horizon)
        g = simulate_model(model, values, pieces, weights)
        yp = joined(counts, g.predictions)[0]
    rec = validation_record(file=vrec.label, t=prep.t,
                            y={o: prep.Y[:, j] for j, o in enumerate(model.outputs)},
                            yhat={o: yp[:, j] for j, o in enumerate(model.outputs)},
                            x0=mode, single=False,
                            units={o: vrec.unit(o) for o in model.outputs},
                            kind=percent_kind(horizon))
    return rec, (prep, yp, np.asarray(g.x0[0], float))
