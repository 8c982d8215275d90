"""Cross coupling (CE150 manual 3.7) → K_r, T0r, Tpr: the main rotor's reaction torque on
the azimuth, τr(s) = Kr·(T0r·s + 1)/(Tpr·s + 1)·u1(s).

Azimuth stabilised (axis inclined, τgext known), the side motor at a constant u2, steps in u1.
The azimuth follows Iφ·φ'' + Bφ·φ' + τgext·sin φ = τ2(u2) − τr; Kr, T0r, Tpr and the initial
azimuth angle and rate are fitted by simulating the whole record (CasADi grey-box), the
lead-lag state starting settled at the first u1. The angle may be absolute or a deviation from
the pre-step steady state (the constant side-rotor torque is then part of the settled angle).

Starting values from the data: Kr from the settled shift of φ after the first step
(τgext·cos φ̄·Δφ = −Kr·Δu1), T0r/Tpr from the initial overshoot over the settled shift, Tpr
from a scan of the simulated cost; a deterministic multi-start follows when the first solution
is poor. The lead-lag's time constants are the hardest part of the CE150 to identify: expect
standard errors of several per cent to tens of per cent.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics)
from heli_id.experiments.ce150.common import angle, bounded, measured_output, simulate_cost
from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
from heli_id.solvers.greybox.engine import fit_greybox
from heli_id.solvers.residuals import Trace, check_simulation
from heli_id.solvers.signals.steady import settled_value
from heli_id.io.params import Parameter
from heli_id.models import ce150
from heli_id.report.figures import cost_figures, simulation_figures

NEEDS = ("tau_gext", "a2", "b2", "I_azim", "B_azim")
CONFIG = ce150.ELEVATION_FIXED_INCLINED
FITTED = ("K_r", "T0r", "Tpr")


def start_values(t, u1, phi, steps, U, x0, vals, y, init) -> dict[str, float]:
    """Kr from the settled shift of φ after the first step (τgext·cos φ̄·Δφ = −Kr·Δu1), the
    ratio T0r/Tpr from the initial overshoot over that shift, Tpr from a scan of the cost."""
    k = steps[0] + 1
    nxt = steps[1] + 1 if steps.size > 1 else t.size
    before = settled_value(phi[:k], 0.5)
    after = settled_value(phi[k:nxt], 0.3)
    du = u1[k] - u1[k - 1]
    Kr0 = -vals["tau_gext"] * math.cos(after) * (after - before) / du
    if not Kr0 > 0:
        Kr0 = 1e-3
    peak = phi[k:nxt][np.argmax(np.abs(phi[k:nxt] - before))] - before
    ratio = float(np.clip(abs(peak / (after - before)) if after != before else 2.0, 1.05, 20))
    grid = np.logspace(-1, 1, 15)
    costs = [simulate_cost({**vals, "K_r": Kr0, "Tpr": T, "T0r": ratio * T}, t, U, x0, CONFIG,
                           y, 1) for T in grid]
    Tpr0 = float(grid[int(np.argmin(costs))])
    return {"K_r": init.get("K_r", Kr0), "Tpr": init.get("Tpr", Tpr0),
            "T0r": init.get("T0r", ratio * Tpr0)}


def check_fit(g) -> None:
    res = g.result
    if not res.success:
        raise FitError(f"cross-coupling: the fit did not converge ({g.solver_status}); try "
                       "--init K_r=…, --init Tpr=…")
    if res.at_bound:
        raise FitError(f"cross-coupling: {', '.join(res.at_bound)} at its bound: the record "
                       "does not show the reaction torque")
    bad = [w for w in res.identifiability.warnings if any(n in w for n in FITTED)]
    if bad:
        raise FitError("cross-coupling: " + "; ".join(bad) + " (give larger or more u1 steps)")


class CrossCoupling(Experiment):
    name = "cross-coupling"
    rig_kind = "ce150"
    summary = "reaction torque lead-lag K_r, T0r, Tpr on the inclined azimuth"
    uses_init = True
    listing = 60                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "cross": ("heli-id fit cross-coupling {C}cross_coupling.csv --params {RIG} -o cross.toml",
                  ("demo",)),
    }
    table_columns = ("t",)
    options = (
        Option("shooting", str, "auto", "single or multiple shooting (auto: single, lifted to "
               "multiple when that fails)", choices=("auto", "single", "multiple")),
    )

    def needs(self, options):
        return NEEDS

    def uses(self, options):
        return ("k_azim", "y_azim0", "T2")

    def gives(self, options):
        return (ParamSpec("K_r", "N*m/MU", "reaction torque gain"),
                ParamSpec("T0r", "s", "reaction lead-lag zero time constant"),
                ParamSpec("Tpr", "s", "reaction lead-lag pole time constant"))

    def _fit(self, records, upstream, options, init):
        rec = self.one_record(records)
        t = rec.uniform_time()
        u1, u2 = rec.signal_or_level("u1"), rec.signal_or_level("u2")
        if np.ptp(u2) > 1e-9:
            raise InputError(f"{rec.label}: 'u2' changes: cross-coupling needs the side motor "
                             "constant")
        steps = np.flatnonzero(np.abs(np.diff(u1)) > 1e-9)
        if steps.size == 0:
            raise InputError(f"{rec.label}: 'u1' never changes: cross-coupling needs steps in u1")
        y, vals, yunit = measured_output(rec, "azim", self.upstream_values(upstream, options),
                                         self.name)
        vals = ce150.complete(vals)
        phi = angle(y, "azim", vals)
        U = np.column_stack([u1, u2])
        x0 = ce150.state(azim=phi[0], u1=u1[0], u2=u2[0])
        start = start_values(t, u1, phi, steps, U, x0, vals, y, init)
        prob = GreyBoxProblem(ce150.ode(CONFIG), ce150.output(CONFIG, (1,)), ce150.PARAMS,
                              {**vals, **start}, list(FITTED), ce150.UNITS,
                              [GreyBoxRecord(t, U, y[:, None], x0,
                                             ce150.free_states("azim", "azim_rate"), rec.label)],
                              lower=bounded(self.name, init,
                                            {"K_r": 1e-8, "T0r": 1e-4, "Tpr": 1e-4}),
                              state_names=ce150.STATES, state_units=ce150.STATE_UNITS,
                              upstream_se=upstream.stderrs(NEEDS + self.uses(options)))
        g = fit_greybox(prob, shooting=options["shooting"])
        check_fit(g)
        res = g.result
        params = {n: Parameter(float(res.values[res.names.index(n)]), ce150.UNITS[n],
                               float(res.stderr[res.names.index(n)]), self.name) for n in FITTED}
        traces = [Trace(t, y, g.predictions[0][:, 0], u1, rec.label)]
        check = check_simulation(traces, unit=yunit)
        figs = simulation_figures("azimuth", traces, check, "y_azim" if yunit == "MU" else "azim",
                                  yunit, "u1")
        diags = {**fit_diagnostics(res), **check.diagnostics(), "shooting": g.shooting,
                 "start": start}
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=check.warnings, figures=figs,
                                upstream_used=self.upstream_used(upstream, options),
                                deferred=[lambda: cost_figures(g.slices(),
                                                               dict(zip(res.names, res.units)))])
