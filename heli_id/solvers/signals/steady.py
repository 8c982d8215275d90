"""Steady-state detection in staircase records.

A staircase record holds a piecewise-constant command u and a response y that settles after
every step (for the CE150 body, a lightly damped pendulum: an oscillation decaying over
several seconds). For each constant-u segment the detector

1. estimates the measurement noise from the first differences of the segment's last third
   (σ = 1.4826·MAD(Δy)/√2, robust to the slow transient) and the encoder quantum from the
   smallest step between distinct values;
2. takes the median of the last fifth as the provisional steady value and marks as settled
   everything after the last sample outside a band of max(4σ, 2 quanta) around it;
3. checks the settled part for drift (its fitted slope over its duration must stay inside the
   band) and for length (at least ``min_samples``).

Each level reports its mean, the standard error of that mean, and how many samples it used;
a level that never settles is kept with ``settled = False`` and a reason, not averaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.solvers.signals.noise import difference_sigma, quantum
from heli_id.solvers.uncertainty import block_mean_se


@dataclass
class SteadyLevel:
    u: float
    y: float
    y_se: float
    n_used: int
    n_total: int
    t_start: float
    t_end: float
    settled: bool
    reason: str = ""


def segments(u: np.ndarray, tol: float | None = None) -> list[tuple[int, int]]:
    """Index ranges [i, j) over which ``u`` is constant (to ``tol``)."""
    u = np.asarray(u, float)
    if u.size == 0:
        return []
    if tol is None:
        span = float(np.ptp(u)) if u.size else 0.0
        tol = 1e-9 + 1e-6 * span
    cuts = np.flatnonzero(np.abs(np.diff(u)) > tol) + 1
    edges = np.concatenate([[0], cuts, [u.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def settle_segment(t: np.ndarray, y: np.ndarray, *, min_samples: int = 10,
                   k_sigma: float = 4.0) -> tuple[int, float, str]:
    """(first settled index, band, reason) for one constant-input segment."""
    n = y.size
    if n < max(min_samples, 5):
        return n, 0.0, f"only {n} samples at this level"
    third = y[-max(n // 3, 5):]
    sigma = difference_sigma(third)
    q = quantum(third)
    tail = y[-max(n // 5, min_samples // 2, 3):]
    ref = float(np.median(tail))
    band = max(k_sigma * sigma, 2.0 * q, 1e-12 * (1 + abs(ref)))
    outside = np.flatnonzero(np.abs(y - ref) > band)
    start = int(outside[-1]) + 1 if outside.size else 0
    if n - start < min_samples:
        return start, band, (f"did not settle: only the last {n - start} samples lie within "
                             f"±{band:.3g} of the final value")
    ts, ys = t[start:], y[start:]
    if ts.size > 2 and np.ptp(ts) > 0:
        slope = np.polyfit(ts - ts[0], ys, 1)[0]
        if abs(slope) * np.ptp(ts) > band:
            return start, band, "still drifting in its settled part"
    return start, band, ""


def find_steady_levels(t: np.ndarray, u: np.ndarray, y: np.ndarray, *, min_samples: int = 10,
                       k_sigma: float = 4.0) -> list[SteadyLevel]:
    """Settled part of every step of a staircase (see the module docstring)."""
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    out = []
    for a, b in segments(u):
        start, band, reason = settle_segment(t[a:b], y[a:b], min_samples=min_samples,
                                             k_sigma=k_sigma)
        ys = y[a + start:b]
        ok = reason == ""
        if ys.size:
            mean = float(ys.mean())
            # samples are correlated (slow residual oscillation, quantisation): use the
            # scatter of block means as the standard error rather than σ/√n
            se = block_mean_se(ys)
        else:
            mean, se = float("nan"), float("nan")
        out.append(SteadyLevel(float(np.median(u[a:b])), mean, se, int(ys.size), b - a,
                               float(t[a + start]) if start < b - a else float(t[b - 1]),
                               float(t[b - 1]), ok, reason))
    return out


def settled_value(x: np.ndarray, frac: float = 0.2) -> float:
    """Mean of the last fraction ``frac`` of x (at least 10 samples): a settled level."""
    return float(np.mean(x[-max(int(frac * x.size), 10):]))
