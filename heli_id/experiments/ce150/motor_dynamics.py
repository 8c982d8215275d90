"""Motor dynamics (CE150 manual 3.6) → T1 and the lag order n1 (``--motor side``: T2, n2).

A step in the command from a settled setpoint, everything else already identified (the body's
I, B, τg and the static curve a, b; the calibration for raw outputs). The motor is n identical
first-order lags, u_d = u/(T·s + 1)ⁿ; the full elevation model (azimuth fixed; for the side
motor the inclined azimuth with the main motor off) is simulated from the step and T fitted
with the initial angle and rate (CasADi grey-box, fixed-step RK4 at the sample time).

``--order 1|2|both`` (default both): with both, each order is fitted and the one with the lower
AIC is reported (n as a parameter without a standard error; the AIC of each in the
diagnostics). The starting value of T comes from a scan of the simulated cost over
0.02-3 s, computed from the data before any optimiser runs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics)
from heli_id.report.figures import Table
from heli_id.experiments.ce150.common import (AXES, OTHER_MOTOR, angle, bounded, commands,
                                              measured_output, require_axis, simulate_cost)
from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
from heli_id.solvers.greybox.engine import fit_greybox
from heli_id.solvers.residuals import Trace, check_simulation
from heli_id.io.params import Parameter
from heli_id.models import ce150
from heli_id.report.figures import cost_figures, simulation_figures


class Setup(NamedTuple):
    command: str
    axis: str
    T: str                   # time-constant key
    n: str                   # lag-order key
    needs: tuple[str, ...]   # the identified body and static curve the step is simulated with


SETUPS = {
    "main": Setup("u1", "elev", "T1", "n1", ("tau_g", "a1", "b1", "I_elev", "B_elev")),
    "side": Setup("u2", "azim", "T2", "n2", ("tau_gext", "a2", "b2", "I_azim", "B_azim")),
}


def config_for(motor: str, n: int) -> ce150.Config:
    if motor == "main":
        return ce150.Config(n1=n, fix_azim=True)
    return ce150.Config(n2=n, fix_elev=True, inclined=True)


class Step(NamedTuple):
    label: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    U: np.ndarray
    x0: np.ndarray
    vals: dict
    yunit: str


def prepare(rec, setup: Setup, motor: str, base) -> Step:
    t = rec.uniform_time()
    u = rec.signal_or_level(setup.command)
    if np.ptp(u) < 1e-6:
        raise InputError(f"{rec.label}: '{setup.command}' never changes: motor-dynamics needs "
                         "a step")
    y, vals, yunit = measured_output(rec, setup.axis, base, "motor-dynamics")
    vals = ce150.complete(vals)
    if motor == "side":
        vals["K_r"] = 0.0
    psi = angle(y, setup.axis, vals)
    x0 = ce150.state(**{setup.axis: psi[0], setup.command: u[0]})
    return Step(rec.label, t, u, y, commands(t.size, **{setup.command: u}), x0, vals, yunit)


def fit_order(step: Step, setup: Setup, motor: str, n: int, init, up_se, shooting):
    """The motor lag of order n: T started from a scan of the simulated cost over 0.02-3 s."""
    cfg = config_for(motor, n)
    which = AXES[setup.axis].output
    grid = np.logspace(np.log10(0.02), np.log10(3.0), 25)
    costs = [simulate_cost({**step.vals, setup.T: T}, step.t, step.U, step.x0, cfg, step.y, which)
             for T in grid]
    T0 = init.get(setup.T, float(grid[int(np.argmin(costs))]))
    free = ce150.free_states(setup.axis, f"{setup.axis}_rate")
    prob = GreyBoxProblem(ce150.ode(cfg), ce150.output(cfg, (which,)), ce150.PARAMS,
                          {**step.vals, setup.T: T0}, [setup.T], ce150.UNITS,
                          [GreyBoxRecord(step.t, step.U, step.y[:, None], step.x0, free,
                                         step.label)],
                          lower=bounded("motor-dynamics", init, {setup.T: 1e-4}),
                          state_names=ce150.STATES,
                          state_units=ce150.STATE_UNITS, upstream_se=up_se)
    return fit_greybox(prob, shooting=shooting), T0


def check_best(g, Tkey: str) -> None:
    res = g.result
    if res.at_bound:
        raise FitError(f"motor-dynamics: {Tkey} at its bound: the step does not show the "
                       "motor lag (too slow a sample rate, or no step in the record)")
    bad = [w for w in res.identifiability.warnings if Tkey in w]
    if bad:
        raise FitError("motor-dynamics: " + "; ".join(bad))


def order_table(fits, Tkey: str) -> Table:
    def T(f):
        return f.result.names.index(Tkey)
    return Table("orders", ["order", f"{Tkey} [s]", "stderr [s]", "AIC", "RMSE"],
                 [[n, float(f.result.values[T(f)]), float(f.result.stderr[T(f)]), f.result.aic,
                   f.result.rmse] for n, (f, _) in fits.items()])


class MotorDynamics(Experiment):
    name = "motor-dynamics"
    rig_kind = "ce150"
    summary = "motor time constant T1 and lag order (--motor side: T2)"
    uses_init = True
    listing = 50                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "lag": ("heli-id fit motor-dynamics {C}motor_dynamics.csv --params body.toml -o lag.toml",
                ("body",)),
        "lag_side": ("heli-id fit motor-dynamics {C}motor_dynamics_side.csv --motor side "
                     "--params {RIG} -o lag_side.toml",
                     ("demo",)),
    }
    table_columns = ("t",)
    options = (
        Option("motor", str, "main", "main motor (u1, elevation) or side motor (u2, inclined "
               "azimuth)", choices=("main", "side")),
        Option("order", str, "both", "lag order 1, 2, or both compared by AIC",
               choices=("1", "2", "both")),
        Option("shooting", str, "auto", "single or multiple shooting (auto: single, lifted to "
               "multiple when that fails)", choices=("auto", "single", "multiple")),
    )

    def check_record(self, record, options):
        motor = options["motor"]
        require_axis(record, SETUPS[motor].axis, OTHER_MOTOR[motor])

    def needs(self, options):
        return SETUPS[options["motor"]].needs

    def uses(self, options):
        a = SETUPS[options["motor"]].axis
        return (f"k_{a}", f"y_{a}0")

    def gives(self, options):
        s = SETUPS[options["motor"]]
        return (ParamSpec(s.T, "s", "motor lag time constant"), ParamSpec(s.n, "1", "lag order"))

    def _fit(self, records, upstream, options, init):
        motor = options["motor"]
        setup = SETUPS[motor]
        step = prepare(self.one_record(records, "step record"), setup, motor,
                       self.upstream_values(upstream, options))
        up_se = upstream.stderrs(setup.needs + self.uses(options))
        fits, warns = {}, []
        for n in ([1, 2] if options["order"] == "both" else [int(options["order"])]):
            g, T0 = fit_order(step, setup, motor, n, init, up_se, options["shooting"])
            if not g.result.success:
                warns.append(f"order {n}: the fit did not converge ({g.solver_status})")
                continue
            fits[n] = (g, T0)
        if not fits:
            raise FitError("motor-dynamics: no order could be fitted; check the step record "
                           "and the upstream body parameters")
        best = min(fits, key=lambda n: fits[n][0].result.aic)
        g, T0 = fits[best]
        check_best(g, setup.T)
        res = g.result
        i = res.names.index(setup.T)
        params = {setup.T: Parameter(float(res.values[i]), "s", float(res.stderr[i]), self.name),
                  setup.n: Parameter(float(best), "1", None, self.name)}
        traces = [Trace(step.t, step.y, g.predictions[0][:, 0], step.u, step.label)]
        check = check_simulation(traces, unit=step.yunit)
        figs = simulation_figures("step", traces, check, f"y_{setup.axis}" if step.yunit == "MU"
                                  else setup.axis, step.yunit, setup.command)
        diags = {**fit_diagnostics(res), **check.diagnostics(), "shooting": g.shooting,
                 "start_T": T0,
                 "aic_by_order": {str(n): f[0].result.aic for n, f in fits.items()},
                 f"{setup.T}_by_order": {str(n): float(f[0].result.values[
                     f[0].result.names.index(setup.T)]) for n, f in fits.items()}}
        notes = []
        if len(fits) > 1:
            other = [n for n in fits if n != best][0]
            notes.append(f"lag order {best} preferred by AIC ({fits[best][0].result.aic:.1f} "
                         f"against {fits[other][0].result.aic:.1f} for order {other})")
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns + check.warnings,
                                notes=notes, figures=figs, tables=[order_table(fits, setup.T)],
                                upstream_used=self.upstream_used(upstream, options),
                                deferred=[lambda: cost_figures(g.slices(),
                                                               dict(zip(res.names, res.units)))])
