"""Where a measured output rests and the model moves it: something holds the rig there.

A lab rig's output can stand still while its inputs go on changing: the pitch on its stop,
the yaw held by static friction. A model without that limit (any linear kind, and a grey-box
model that lacks it) cannot follow; its fit is drawn through the stretch, which bends it
elsewhere (a gain or a mode made to keep the output still). :func:`held_stretches` finds
the stretches of a record where

- the measured output stays within a band of the sensor's resolution (twice the smallest
  step between samples, and at least :data:`BAND_SHARE` of the output's spread) for at least
  :data:`MIN_SHARE` of the record, and
- the model's output moves over that stretch by more than :data:`MOVE_BANDS` bands and
  :data:`MOVE_SHARE` of the measured spread.

Both conditions are needed: an output at rest that the model also holds (a settled step, an
input that does not reach it) is fitted, not held. A noisy sensor never rests within the
band, so the test stays silent on it: it says what it sees, it does not prove its absence.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

MIN_SHARE = 0.10     # a rest counts from a tenth of the record
BAND_SHARE = 1e-3    # the band is at least this share of the output's spread
MOVE_BANDS = 10.0    # the model must move the output by more than this many bands ...
MOVE_SHARE = 0.02    # ... and by more than this share of the measured spread
BLOCKS = 400         # the scan runs over about this many blocks, then refines the ends


class Held(NamedTuple):
    """One stretch [t0, t1] (s) over which the measured output rests near ``value`` while
    the model moves it by ``moves`` (the range of its output there), both in the output's
    unit."""

    t0: float
    t1: float
    value: float
    moves: float


def _band(y: np.ndarray) -> float:
    d = np.abs(np.diff(y))
    d = d[d > 0]
    q = float(d.min()) if d.size else 0.0
    return max(2.0 * q, BAND_SHARE * float(np.ptp(y)))


def _extend(y: np.ndarray, lo: float, hi: float, band: float, idx: np.ndarray) -> tuple[int, float, float]:
    """How many of the samples y[idx] (in order, from the stretch's edge outwards) keep the
    stretch within the band, and the stretch's new low and high."""
    if idx.size == 0:
        return 0, lo, hi
    seg = y[idx]
    rlo = np.minimum(lo, np.minimum.accumulate(seg))
    rhi = np.maximum(hi, np.maximum.accumulate(seg))
    bad = np.flatnonzero(rhi - rlo > band)
    k = int(bad[0]) if bad.size else seg.size
    return k, (float(rlo[k - 1]) if k else lo), (float(rhi[k - 1]) if k else hi)


def rests(y: np.ndarray, band: float, min_len: int) -> list[tuple[int, int]]:
    """Index ranges [i, j) of at least ``min_len`` samples over which y stays within a band
    of width ``band`` (a scan over blocks, whose ends are then refined sample by sample)."""
    n = y.size
    b = max(1, n // BLOCKS)
    starts = np.arange(0, n, b)
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    out: list[tuple[int, int]] = []
    i, done = 0, 0
    while i < starts.size:
        L, H = float(lo[i]), float(hi[i])
        if H - L > band:
            i += 1
            continue
        j = i + 1
        while j < starts.size and max(H, hi[j]) - min(L, lo[j]) <= band:
            L, H = min(L, float(lo[j])), max(H, float(hi[j]))
            j += 1
        s, e = int(starts[i]), int(starts[j]) if j < starts.size else n
        k, L, H = _extend(y, L, H, band, np.arange(s - 1, max(done, s - b) - 1, -1))
        s -= k
        k, L, H = _extend(y, L, H, band, np.arange(e, min(n, e + b)))
        e += k
        if e - s >= min_len:
            out.append((s, e))
        done, i = e, j
    return out


def held_stretches(t: np.ndarray, y: np.ndarray, yhat: np.ndarray) -> list[Held]:
    """The stretches where the measured ``y`` rests and the model's ``yhat`` moves (see the
    module's docstring); none for a record too short or not finite."""
    t, y, yhat = (np.asarray(a, float) for a in (t, y, yhat))
    if y.size < 20 or not (np.all(np.isfinite(y)) and np.all(np.isfinite(yhat))):
        return []
    spread = float(np.ptp(y))
    if spread == 0:
        return []
    band = _band(y)
    out = []
    for s, e in rests(y, band, max(10, int(np.ceil(MIN_SHARE * y.size)))):
        moves = float(np.ptp(yhat[s:e]))
        if moves > MOVE_BANDS * band and moves > MOVE_SHARE * spread:
            out.append(Held(float(t[s]), float(t[e - 1]), float(np.median(y[s:e])), moves))
    return out


def held_text(held: list[Held], unit: str, duration: float, windows: str) -> str:
    """One line for the stretches of one output and record (``windows``: the options that
    choose the window, as the command spells them)."""
    u = f" {unit}" if unit and unit != "1" else ""
    spans = ", ".join(f"{h.t0:.4g}–{h.t1:.4g} s" for h in held)
    share = sum(h.t1 - h.t0 for h in held) / duration if duration > 0 else 0.0
    return (f"the measured output rests over t = {spans} ({100 * share:.0f} % of "
            f"the record) while the model moves it by up to {max(h.moves for h in held):.3g}{u}: "
            "something holds the rig there (a stop, static friction) that the model lacks, and "
            f"the fit is drawn through it; fit a window without it ({windows}) or a model with "
            "that limit")


def held_warning(t: np.ndarray, y: np.ndarray, yhat: np.ndarray, unit: str,
                 windows: str = "--t-start/--t-end") -> str | None:
    """:func:`held_text` of the record's held stretches, or None."""
    held = held_stretches(t, y, yhat)
    if not held:
        return None
    t = np.asarray(t, float)
    return held_text(held, unit, float(t[-1] - t[0]), windows)
