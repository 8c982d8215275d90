"""An ARX model on a record (``fit arx --validate`` and ``heli-id validate`` of its file, by
one code path): how its simulation starts, and the record's validation record.

A(q)·(y − ȳ) = Σ_j B_j(q)·(u_j − ū_j) simulated on a record (about the estimation record's
operating point ū, ȳ, stored in the file, not the record's own; decimated to the model's
sample time) needs what the record does not hold: the outputs and inputs before
its first sample. ``x0`` says how they are taken (MATLAB ``compare``'s InitialCondition for an
idpoly model):

- ``data`` (the fit's own; the default): the record's first n0 = max(na, nk + nb − 1)
  samples are the past, the simulation runs from sample n0 (those n0 samples are the data);
- ``estimate`` (``compare``'s 'e'): the simulation from rest plus the free response of the
  unknown past, fitted to the record by least squares. The past enters A(q)·y = x + d as a
  correction d(k) at the first n = max(na, deg B_j) samples only, so the free responses span
  the impulse responses of 1/A(q) started at k = 0 … n−1: n coefficients, the same span as
  the initial state of the model's n-state realisation that ``compare`` estimates;
- ``zero`` (``compare``'s 'z'): past inputs and outputs at the operating point (rest);
- ``fit``: refused. ``fit arx`` solves least squares on the equation error, which takes every
  lag from the record itself: no initial state is estimated, none is stored to reuse.
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import InputError

#: the initial-state rules of an ARX simulation (module docstring), the fit's own first
X0_MODES = ("data", "estimate", "zero", "fit")
X0_HELP = ("initial state on the validation records: data (the record's first samples start "
           "the simulation, as the fit's own), estimate (the past's free response fitted to "
           "the record by least squares, MATLAB compare's 'e'), zero (rest at the operating "
           "point, 'z'); fit is refused (an ARX fit estimates no initial state); default: data")


def check_x0(mode: str, option: str, where: str) -> str:
    """``mode`` if an ARX simulation takes it; else one line saying why not."""
    if mode == "fit":
        raise InputError(f"{where}: {option} fit: an ARX fit estimates no initial state to "
                         "reuse (least squares on the equation error takes every lag from the "
                         f"record itself): give {option} data, estimate or zero")
    if mode not in X0_MODES:
        raise InputError(f"{where}: {option} {mode}: an ARX simulation starts from data, "
                         "estimate or zero")
    return mode


def arx_response(A, Bs, y, U, mode: str) -> np.ndarray:
    """A(q)·y = Σ_j B_j(q)·u_j simulated from the inputs ``U`` (one column per B_j), started
    by ``mode`` (module docstring): ``y`` the measured output, for ``data`` and ``estimate``."""
    from heli_id.solvers.recursion import lfilter, lfiltic

    A = np.asarray(A, float)
    y = np.asarray(y, float)
    x = sum(lfilter(np.asarray(b, float), [1.0], U[:, j]) for j, b in enumerate(Bs))
    x = np.asarray(x, float) * np.ones(y.size)
    if mode == "data":
        n0 = max([A.size - 1] + [len(b) - 1 for b in Bs] + [1])
        zi = lfiltic([1.0], A, y[:n0][::-1], x[:n0][::-1])
        out = np.array(y, float)
        out[n0:], _ = lfilter([1.0], A, x[n0:], zi=zi)
        return out
    rest = lfilter([1.0], A, x)
    if mode == "zero":
        return rest
    check_x0(mode, "x0", "arx")
    n = min(max([A.size - 1] + [len(b) - 1 for b in Bs]), y.size)
    if n == 0:
        return rest
    H = np.empty((y.size, n))
    pulse = np.zeros(y.size)
    for m in range(n):
        pulse[:] = 0.0
        pulse[m] = 1.0
        H[:, m] = lfilter([1.0], A, pulse)
    scale = np.maximum(np.linalg.norm(H, axis=0), 1e-300)
    c, *_ = np.linalg.lstsq(H / scale, y - rest, rcond=None)
    return rest + (H / scale) @ c


def arx_on_record(vrec, v, A, B, outputs, Ts: float | None, mode: str, source: str = ""):
    """The model (``A``: output -> A(q); ``B``: output -> its B_j(q), in the order of the
    inputs) on one record ``vrec``, ``v`` its signals about the model's operating point and
    decimated to its sample time ``Ts`` [s] (:func:`heli_id.kinds.arx.experiment.prepare`):
    (t, measured, simulated), the last two by output and raw, y = ȳ + G(u − ū) (the
    estimation record's ȳ, ū: never the record's own mean); a simulation that overflows is
    refused naming ``source`` (the parameter file, or the fit)."""
    from heli_id.kinds.base import finite_simulation

    tv = v.times()
    ys = {o: v.y0[j] + v.Y[:, j] for j, o in enumerate(outputs)}
    with np.errstate(over="ignore", invalid="ignore"):      # an overflow is refused below
        yh = {o: v.y0[j] + arx_response(A[o], B[o], v.Y[:, j], v.U, mode)
              for j, o in enumerate(outputs)}
    finite_simulation(source or "arx", vrec.label, tv, yh)
    return tv, ys, yh


def arx_validation(vrec, v, A, B, outputs, Ts, mode: str, source: str = ""):
    """One record's ValidationRecord (:func:`arx_on_record`) and its figures."""
    from heli_id.kinds.validating import record_figure
    from heli_id.solvers.validation_records import validation_record

    tv, ys, yh = arx_on_record(vrec, v, A, B, outputs, Ts, mode, source)
    rec = validation_record(file=vrec.label, t=tv, y=ys, yhat=yh, x0=mode,
                            single=len(outputs) == 1,
                            units={o: vrec.unit(o) for o in outputs}, kind="simulation")
    figs = [record_figure(f"arx_{o}", rec, tv, ys[o], yh[o], o, vrec.unit(o)) for o in outputs]
    return rec, figs
