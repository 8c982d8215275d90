"""A deterministic global search for the grey-box engine (:mod:`heli_id.solvers.greybox.engine`):
a space-filling multi-start over the fitted model parameters, each start refined by the
engine, the distinct optima kept with their costs.

- **Where the starts lie.** An unscrambled Halton design (the same starts on every run) in a
  box about the start: a parameter bounded on both sides spans its bounds; a positive one
  (start > 0, lower bound ≥ 0) spans start/10 … start·10 in log scale (a rate, a gain, a
  time constant is known to a factor, not to a difference); any other spans start ± 3·|start|,
  or, from a start of 0, ± the change that alone would move the weighted outputs by as much
  as the start misses them (‖r‖/‖∂r/∂θ_j‖ at the start). Everything is clipped to the bounds.
  A parameter the start cannot see (a zero Jacobian column: the identifiability analysis
  calls it unidentifiable there) is held at its start. Initial states start where the fit's
  own start has them, and are estimated with the rest.
- **Cheaply first.** Every start gets a few Levenberg–Marquardt iterations of single shooting:
  the whole record simulated (the compiled loops are the fit's own: nothing is rebuilt), the
  residuals of every q-th sample fitted (about 3 000 rows: the linear algebra, not the
  simulation, is what a long record costs). The two best are then refined on every sample
  (at most three times the iterations the fit from the user's start took, or 30, carried on
  only when already below that fit's cost), unless they ended above three times the cost of
  the fit from the user's start, and compared with that fit by their cost. Starts whose simulation is not finite are dropped.
- **Distinct optima.** Solutions whose parameters agree within 1 % of their scale are one
  optimum; the list (cost, fit % per output, parameter values) is sorted by cost.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from heli_id.solvers.nonlinear import halton

#: Levenberg–Marquardt iterations of a start's cheap refinement
CHEAP_ITERATIONS = 6
#: starts refined fully after the cheap round
FULL = 2
#: parameters agreeing within this fraction of their scale are the same optimum
SAME = 0.01
#: a start is refined fully when its cheap refinement ends below this multiple of the cost
#: of the fit from the user's start
PROMISING = 3.0
#: the fraction of the design points (the lowest costs at their start) refined cheaply
REFINED = 0.5
#: residual rows the cheap refinement fits (whole samples, evenly spread)
CHEAP_ROWS = 3000


def cheap_rows(eng) -> np.ndarray | None:
    """Every q-th sample's residuals (all outputs of it), q such that about
    :data:`CHEAP_ROWS` remain; None when the record is that short already."""
    ny = eng.dims.ny
    total = sum(rec.t.size for rec in eng.problem.records)
    q = total * ny // CHEAP_ROWS
    if q < 2:
        return None
    samples = np.arange(0, total, q)
    return (samples[:, None] * ny + np.arange(ny)[None, :]).ravel()


class Optimum(NamedTuple):
    cost: float                 # ½‖r‖² (weighted residuals)
    z: np.ndarray               # the scaled decision vector
    origin: str                 # "start" or "design point K"
    fit: Any                    # the engine's GreyBoxFit


def start_box(eng, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, log-scaled, varied) of the model parameters' box, in unscaled values
    (module docstring)."""
    k = eng.n_params
    w0 = (z0 * eng.scale)[:k]
    lo, hi = eng.lower[:k].copy(), eng.upper[:k].copy()
    with np.errstate(all="ignore"):
        r0, J0 = eng.residual_jacobian(z0 * eng.scale)
    cn = np.linalg.norm(J0[:, :k], axis=0) if np.all(np.isfinite(J0)) else np.zeros(k)
    varied = cn > 1e-8 * max(cn.max(initial=0.0), 1e-300)
    reach = np.linalg.norm(r0) / np.where(cn > 0, cn, np.inf) if np.all(np.isfinite(r0)) \
        else np.zeros(k)
    both = np.isfinite(lo) & np.isfinite(hi)
    log = np.where(both, lo > 0, (w0 > 0) & (lo >= 0))
    a = np.where(log, w0 / 10, np.where(w0 != 0, w0 - 3 * np.abs(w0), w0 - reach))
    b = np.where(log, w0 * 10, np.where(w0 != 0, w0 + 3 * np.abs(w0), w0 + reach))
    a = np.where(both, lo, np.maximum(a, lo))
    b = np.where(both, hi, np.minimum(b, hi))
    varied &= np.isfinite(a) & np.isfinite(b) & (b > a)
    log &= a > 0
    return a, b, log, varied


def design(eng, z0: np.ndarray, n: int) -> list[np.ndarray]:
    """``n`` scaled starts (module docstring): the model parameters from the Halton design in
    their box, the initial states as in z0."""
    k = eng.n_params
    a, b, log, varied = start_box(eng, z0)
    if n <= 0 or not varied.any():
        return []
    u = halton(int(varied.sum()), n + 1)[1:]
    out = []
    for row in u:
        w = (z0 * eng.scale).copy()
        v = np.flatnonzero(varied)
        la, lb = np.log(np.where(log[v], a[v], 1.0)), np.log(np.where(log[v], b[v], 1.0))
        w[v] = np.where(log[v], np.exp(la + row * (lb - la)), a[v] + row * (b[v] - a[v]))
        span = b[:k] - a[:k]
        w[:k] = np.clip(w[:k], a + 1e-9 * span, b - 1e-9 * span)
        out.append(w / eng.scale)
    return out


def distinct(optima: list[Optimum], n_params: int, scale: np.ndarray) -> list[Optimum]:
    """One entry per optimum (module docstring), the lowest cost first."""
    out: list[Optimum] = []
    for o in sorted(optima, key=lambda o: o.cost):
        w = o.z[:n_params] * scale[:n_params]
        ref = np.maximum(np.abs(scale[:n_params]), 1e-12)
        if not any(np.all(np.abs(w - q.z[:n_params] * scale[:n_params]) <= SAME * np.maximum(
                ref, np.abs(w))) for q in out):
            out.append(o)
    return out


def global_search(eng, first, z0: np.ndarray, n: int, poor) -> tuple[Any, list[Optimum]]:
    """The best of ``first`` (the fit from the user's start, a GreyBoxFit) and the refined
    design starts; and the distinct optima found. ``poor(fit)`` marks fits not to prefer
    (not converged, an output no better than its mean)."""
    cheap, ranked = [], []
    rows = cheap_rows(eng)
    for i, z in enumerate(design(eng, z0, n)):
        with np.errstate(all="ignore"):
            r = eng.residual(z * eng.scale)
        if np.all(np.isfinite(r)):
            ranked.append((float(r @ r), i, z))
    ranked.sort(key=lambda c: c[0])
    for _, i, z in ranked[:max(FULL, int(np.ceil(n * REFINED)))]:
        zc, status, _ = eng.single(z, max_iter=CHEAP_ITERATIONS, rows=rows)
        with np.errstate(all="ignore"):
            rc = eng.residual(zc * eng.scale)
        if np.all(np.isfinite(rc)):
            cheap.append((0.5 * float(rc @ rc), i, zc))
    cheap.sort(key=lambda c: c[0])
    c_first = 0.5 * first.result.ssr
    found = [Optimum(c_first, first.result.values / eng.scale, "start", first)]
    # refined fully: the best few, unless a few iterations left them far above the start's
    # optimum (a basin that deep is not what they are heading for)
    promising = [c for c in cheap if not np.isfinite(c_first) or c[0] < PROMISING * c_first]
    cap = max(30, 3 * first.iterations)
    for _, i, zc in promising[:FULL]:
        zs, status, it = eng.single(zc, max_iter=cap)
        if status == "max_iter" and 0.5 * float(np.sum(eng.residual(zs * eng.scale) ** 2)) \
                < c_first:                # heading below the start's optimum: carry on
            zs, status, more = eng.single(zs)
            it += more
        g = eng.finish(zs, status, it + CHEAP_ITERATIONS, "single")
        if np.isfinite(g.result.ssr):
            found.append(Optimum(0.5 * g.result.ssr, zs, f"design point {i + 1}", g))
    good = [o for o in found if not poor(o.fit)] or found
    best = min(good, key=lambda o: o.cost)
    return best.fit, distinct(found, eng.n_params, eng.scale)
