"""``fit ss --structure auto``: whether the outputs share modes, decided so that the choice
carries over to the next record.

Each output's own modes first (:func:`heli_id.kinds.ss.fit.fit_per_output`: a MISO model per
output, as a MATLAB user fits them one by one, polished jointly). From that model the coupled
canonical form is refined, every output's entries of C free (the other outputs' from 0): the
per-output optimum is one point of the coupled family, so the coupled fit starts where the
data already are, and is cheap. A mode counts as shared when a second output sees it at ≥ 3
standard errors (:func:`shared_groups`: the joint Wald statistic of the block's entries of C in
that output, with the fit's autocorrelation-consistent covariance) **in the whole record and
in each half of it, at one value**: the coupled model refined on the first half and on the
second (the states carried across the cut) must each show every shared block at ≥ 3 standard
errors and within 3 standard errors of the whole record's entries.

Why the halves: on a log where one voltage drives both outputs at once, the data cannot tell a
mode the outputs really share from one output following the other's state by the record's
coincidence (the 2-DOF lab's pitch log: pitch seems to see the yaw rate at 5 standard errors
over the whole record, at the opposite sign on its first half). Such a coupling moves with the
window, and carries one output's drift into the other on the next record; a shared motor or
body mode holds on every part of an informative record. The coupled model is kept where it
converged, lowers the cost and shares its modes so; else the per-output one, and the note says
which test decided.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import numpy as np

from heli_id.kinds import ss
from heli_id.kinds.ss import sens

#: χ² quantiles of probability 0.9973 (3 standard errors of one normal) for 1 and 2 entries
WALD = {1: 9.0, 2: 11.83}
MIN_HALF = 200      # samples per record half below which the halves decide nothing
HALF_ITER = 20      # iterations of a half's refit from the whole record's optimum


def _wald_limit(k: int) -> float:
    return WALD.get(k, 9.0 + 2.83 * (k - 1))


def _wald(c: np.ndarray, V: np.ndarray) -> float:
    if not np.all(np.isfinite(V)) or not np.all(np.isfinite(c)):
        return float("nan")
    with np.errstate(all="ignore"):
        return float(c @ np.linalg.lstsq(V, c, rcond=1e-12)[0])


def shared_groups(fit, canon: ss.Canonical) -> list[list[str]]:
    """The groups of C entries (one output, one block of another output: a real pole's one
    entry, a pair's two, strongly correlated, tested together) that stand from 0 by the Wald
    statistic cᵀΣ⁻¹c at the level of ≥ 3 standard errors of one entry."""
    start, q = {}, 0
    for b, (size, _) in enumerate(canon.blocks):
        for j in range(size):
            start[q + j + 1] = b
        q += size
    groups: dict = {}
    for k, name in enumerate(fit.names):
        if name.startswith("C_") and "_x" in name:
            y, j = name[2:].rsplit("_x", 1)
            groups.setdefault((y, start[int(j)]), []).append(k)
    out = []
    for ks in groups.values():
        w = _wald(np.asarray(fit.values)[ks], np.asarray(fit.covariance)[np.ix_(ks, ks)])
        if np.isfinite(w) and w >= _wald_limit(len(ks)):
            out.append([fit.names[k] for k in ks])
    return out


def shared_modes(fit, canon: ss.Canonical) -> list[tuple[str, float, float]]:
    """(entry, value, stderr) of every entry of the shared groups (:func:`shared_groups`)."""
    index = {n: k for k, n in enumerate(fit.names)}
    return [(n, float(fit.values[index[n]]), float(fit.stderr[index[n]]))
            for g in shared_groups(fit, canon) for n in g]


def cost(f) -> float:
    """Σ over outputs of ln SSR_i up to constants, ln (1 − fit_i)²: the outputs compared
    whatever their weights."""
    return cost_of(f.fit_percent)


def halves(model: ss.Model, records):
    """The records cut at their middles: (first halves, second halves) and the model's start
    for each (the second from the model's state at the cut, every start estimated)."""
    S = dataclasses.replace(model.setup, x0=True)
    x0s = model.x0 or [np.zeros(S.n)] * len(records)
    first, second, x_first, x_cut = [], [], [], []
    for (u, y), x0 in zip(records, x0s):
        k = u.shape[0] // 2
        first.append((u[:k], y[:k]))
        second.append((u[k:], y[k:]))
        x_first.append(np.asarray(x0, float))
        x_cut.append(sens.trajectory(model, u[:k + 1], y[:k + 1], x0)[k])
    starts = [dataclasses.replace(model, setup=S, x0=xs) for xs in (x_first, x_cut)]
    return [first, second], starts


def holds_in_halves(joint, records, refit) -> tuple[list[list[str]], str]:
    """The shared groups of ``joint`` (an SSFit of the coupled form) that stand at ≥ 3
    standard errors in a refit on each half of the records, within 3 standard errors (the
    half's) of the whole record's entries; ``refit(model, records, canon)`` gives a half's
    SSFit, the half's start kept in the whole record's form ``canon`` (its names the same).
    Returns (the groups that hold, why the first that does not failed)."""
    groups = shared_groups(joint.fit, joint.canon)
    if min(u.shape[0] for u, _ in records) < 2 * MIN_HALF:
        return groups, ""
    whole = dict(zip(joint.fit.names, np.asarray(joint.fit.values)))
    parts, starts = halves(joint.model, records)
    holding, why = list(groups), ""
    for label, part, start in zip(("first", "second"), parts, starts):
        if not holding:
            break
        try:
            half = refit(start, part, joint.canon)
        except (ValueError, np.linalg.LinAlgError):
            return [], f"the coupled model does not refine on the record's {label} half"
        index = {n: k for k, n in enumerate(half.fit.names)}
        for g in list(holding):
            ks = [index.get(n) for n in g]
            if None in ks:
                holding.remove(g)
                why = why or f"{', '.join(g)}: not in the {label} half's model"
                continue
            c = np.asarray(half.fit.values)[ks]
            V = np.asarray(half.fit.covariance)[np.ix_(ks, ks)]
            lim = _wald_limit(len(g))
            seen, moved = _wald(c, V), _wald(c - np.array([whole[n] for n in g]), V)
            if not (seen >= lim and moved < lim):
                holding.remove(g)
                why = why or (", ".join(f"{n} = {whole[n]:.3g} (record) / {v:.3g} ({label} "
                                        f"half)" for n, v in zip(g, c))
                              + f": the shared mode does not hold on the record's {label} "
                              f"half ({np.sqrt(max(seen, 0)):.1f} standard errors from 0 "
                              f"there, {np.sqrt(max(moved, 0)):.1f} from the record's value)")
    return holding, why


# ------------------------------------------------------------------------- the choice
class Fits(NamedTuple):
    """The fits the choice runs, :mod:`heli_id.kinds.ss.fit`'s (passed in: that module calls
    this one)."""

    fit_per_output: Callable
    fit_coupled: Callable
    polish: Callable
    output_weights: Callable
    starts_for: Callable
    mark_chosen: Callable


def try_fit(fit, *args, raising: bool = False, **kw):
    """The fit, its shared modes found; None where no model simulates (``raising``: its
    error raised instead)."""
    try:
        out = fit(*args, **kw)
    except (ValueError, np.linalg.LinAlgError):
        if raising:
            raise
        return None
    if out.structure == "coupled":
        out.shared = shared_modes(out.fit, out.canon)
    return out


def choose(args, structure: str, F: Fits):
    """The model of ``structure`` (``args``: those of :func:`heli_id.kinds.ss.fit.fit_ss`
    as a tuple, ``F`` its fits); auto: :func:`auto`."""
    records, orders, *_, setup = args
    l = setup["l"]
    if structure == "per-output" and l > 1:
        return F.fit_per_output(*args)
    if structure == "coupled" or l == 1 or max(orders) < l:
        return coupled_search(args, F)
    return auto(args, F)


def coupled_search(args, F: Fits):
    """The coupled form from the subspace starts (every weighting where PO-MOESP's does not
    converge), and from the per-output model where none converges: the lowest cost."""
    records, orders, *_, setup = args
    l = setup["l"]
    try:
        starts = F.starts_for(records, orders, setup)      # made once, for both attempts
        coupled, error = try_fit(F.fit_coupled, *args, starts=starts, raising=True), None
    except (ValueError, np.linalg.LinAlgError) as e:
        starts, coupled, error = None, None, e
    if coupled is not None and (coupled.status == "converged" or l == 1 or max(orders) < l):
        return coupled
    per = try_fit(F.fit_per_output, *args) if l > 1 and starts is not None else None
    if per is not None and (coupled is None or per.model.setup.n == coupled.model.setup.n):
        again = try_fit(F.fit_coupled, *args, extra=[per.model], starts=starts)
        if again is not None and (coupled is None or cost(again) < cost(coupled)):
            coupled = again
    if coupled is None:
        raise error if error is not None else ValueError(
            "no start of the chosen order refines to a model that simulates")
    return coupled


def auto(args, F: Fits):
    """Per-output, or coupled where the record determines a shared mode on both its halves
    (the module's rule). The coupled model is the one refined from the per-output model or,
    where that refinement does not converge (the per-output model far from a coupled
    optimum: a truly coupled plant), the subspace start's coupled fit when it costs less.
    ``why`` of the fit returned says which test decided."""
    records, orders, names_in, names_out, units, max_iter, setup = args
    per = try_fit(F.fit_per_output, *args)
    if per is None:
        return coupled_search(args, F)
    w = F.output_weights(per.model, records)

    def refit(model, recs, canon):
        return F.polish(model, recs, per.singular_values, [], names_in, names_out, units,
                        "converged", w, iters=HALF_ITER, canon=canon)
    try:
        starts = F.starts_for(records, orders, setup)
    except (ValueError, np.linalg.LinAlgError):
        starts = None
    joint = None
    if starts is None or not _start_beats(starts, per):
        try:
            joint = F.polish(per.model, records, per.singular_values, per.trials, names_in,
                             names_out, units, "converged", w, canon=per.canon)
            joint.shared = shared_modes(joint.fit, joint.canon)
            joint.decimation = per.decimation
        except (ValueError, np.linalg.LinAlgError):
            joint = None
    if starts is not None and (joint is None or joint.status != "converged"):
        other = try_fit(F.fit_coupled, *args, more=False, starts=starts)
        if other is not None and (joint is None or cost(other) < cost(joint)):
            joint = other
    if joint is None or cost(joint) >= cost(per):
        per.why = "the coupled fit from it does not improve on it"
        return per
    if not joint.shared:
        per.why = "the coupled fit showed no mode in a second output beyond 3 standard errors"
        return per
    holding, why = holds_in_halves(joint, records, refit)
    if not holding:
        per.why = why
        return per
    entries = {n: (v, e) for n, v, e in joint.shared}
    joint.why = "a mode shows in a second output, on each half of the record too: " + ", ".join(
        f"{n} = {entries[n][0]:.3g} ± {entries[n][1]:.2g}" for g in holding for n in g)
    F.mark_chosen(per.trials, joint)
    return joint


def _start_beats(starts, per) -> bool:
    """Whether a coupled subspace start of the per-output model's order, before any
    refinement, already simulates the records better than the refined per-output model: a
    plant whose outputs share modes, where the coupled fit is started from the subspace and
    not from the per-output model (far from its optimum)."""
    got = starts[2].get(per.model.setup.n)
    return got is not None and cost_of(got[1]) < cost(per)


def cost_of(fit_percent) -> float:
    """:func:`cost` of fit % per output."""
    return float(sum(2 * np.log(max(1 - v / 100, 1e-150)) for v in fit_percent))


#: records of more than PREFIX_FROM samples (over all records) choose their order and
#: structure on their first SEARCH_SAMPLES samples; the model chosen is then polished on all
SEARCH_SAMPLES = 10_000
PREFIX_FROM = 3 * SEARCH_SAMPLES


def on_a_prefix(choice, args, structure: str, F: Fits):
    """``choice(args, structure)`` on the records' first SEARCH_SAMPLES samples (each record
    its share) when they hold more than PREFIX_FROM, then the model polished on the whole
    records: the
    search's many refinements cost what a 10 000-sample record costs, and the polish starts
    within a few of the whole record's standard errors of its optimum (√(N/10 000) of the
    prefix's), a few iterations."""
    records, orders, names_in, names_out, units, max_iter, setup = args
    total = sum(u.shape[0] for u, _ in records)
    need = 10 * max(orders) * (setup["m"] + setup["l"])
    if total <= PREFIX_FROM:
        return choice(args, structure, F)
    share = max(need, SEARCH_SAMPLES // len(records))
    head = [(u[:share], y[:share]) for u, y in records]
    found = choice((head, *args[1:]), structure, F)
    w = F.output_weights(found.model, records)
    out = F.polish(found.model, records, found.singular_values, found.trials, names_in,
                   names_out, units, found.status, w, own=found.structure == "per-output",
                   canon=found.canon)
    out.structure, out.why, out.decimation = found.structure, found.why, found.decimation
    if out.structure == "coupled":
        out.shared = shared_modes(out.fit, out.canon)
    F.mark_chosen(found.trials, out)
    return out
