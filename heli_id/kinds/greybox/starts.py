"""``fit greybox --init NAME=VALUE`` of a fitted parameter: one start beside the model's own
(the model file's values, then --params'), not in its place. Each start is fitted as a fit
without --init is (its own global search about it, the noise-weight refits, the lift to
multiple shooting), and the better kept: a converged fit before one that did not, then the
lower cost ½‖w⊙(ŷ − y)‖² with one weighting for both (the outputs' spread over the records,
or none with --weights none), so that a start far off — ``ae1=1e6`` on a model whose data say
1 — is outdone, not followed to a fit that does not converge. A start that fails (diverges,
the model not finite along it) gives way to the other; the notes say which start won, and
``diagnostics.starts`` gives both costs.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError


class Run(NamedTuple):
    """The fit from one start: its records (whole, and the pieces a horizon cuts them into,
    with their counts), the engine's problem, its fit and output weights."""
    whole: list
    preps: list
    counts: Any
    prob: Any
    g: Any
    w: np.ndarray


def attempt(fit: Callable[[], Run], alone: bool) -> Run | Exception:
    """``fit()``; beside another start (not ``alone``), its failure as the value."""
    if alone:
        return fit()
    try:
        return fit()
    except (FitError, InputError) as e:
        return e


def run_cost(run: Run, weighting: str) -> float:
    """½‖w⊙(ŷ − y)‖² of the run's predictions, w the outputs' spread (none: 1)."""
    from heli_id.solvers.greybox.modelfile import spread_weights

    w = np.ones(run.preps[0].Y.shape[1]) if weighting == "none" else spread_weights(run.preps)
    with np.errstate(all="ignore"):
        c = 0.5 * sum(float(np.sum(((p.Y - yp) * w) ** 2))
                      for p, yp in zip(run.preps, run.g.predictions))
    return c if np.isfinite(c) else np.inf


def best_run(runs: dict, starts: dict, fit, weighting: str) -> tuple[Run, list[str], dict]:
    """(the run kept, the note on the starts, ``diagnostics.starts``) of the runs by start
    ("own", and "init" when --init moved a fitted parameter)."""
    if len(runs) == 1:
        return next(iter(runs.values())), [], {}
    ok = {k: r for k, r in runs.items() if isinstance(r, Run)}
    if not ok:                          # both failed: say both
        e = runs["init"]
        raise type(e)(f"{e}; from the model's own start: {runs['own']}") from None
    moved = {k: starts["init"][k] for k in fit if starts["init"][k] != starts["own"][k]}
    cost = {k: run_cost(r, weighting) for k, r in ok.items()}
    lost = {k: r.g.solver_status in ("max_iter", "stalled") or not np.isfinite(cost[k])
            for k, r in ok.items()}
    kept = min(ok, key=lambda k: (lost[k], cost[k]))
    other = "own" if kept == "init" else "init"
    said = {"init": "--init's", "own": "the model's own"}
    shown = {k: ", ".join(f"{n} = {starts[k][n]:g}" for n in moved) for k in said}
    weights = "the outputs unweighted" if weighting == "none" else \
        "the outputs weighted by their spread"
    if other not in ok:
        why = f"failed ({runs[other]})"
    elif not np.isfinite(cost[other]):
        why = "diverged (no finite simulation)"
    else:
        why = f"reached {cost[other]:.6g}" + (" and did not converge" if lost[other] else "")
    note = (f"starts: --init's ({shown['init']}) beside the model's own ({shown['own']}), "
            f"each searched: {said[kept]} kept (cost {cost[kept]:.6g}, ½‖w⊙(ŷ − y)‖² with "
            f"{weights}); {said[other]} {why}")
    record = {"kept": kept, "init": moved,
              "cost": {k: (cost[k] if np.isfinite(cost.get(k, np.inf)) else None)
                       for k in ("own", "init")}}
    return ok[kept], [note], record
