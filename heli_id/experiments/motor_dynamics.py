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

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec, Table,
                                      fit_diagnostics)
from heli_id.experiments.dynamic import (upstream_stderrs, angle, check_uniform, fit_figures, input_signal,
                                         measured_output, simulate_cost)
from heli_id.fitting.greybox import GreyBoxProblem, GreyBoxRecord, fit_greybox
from heli_id.io.params import Parameter
from heli_id.models import ce150

SETUP = {  # motor: (command, axis, T key, n key, needs, config maker, state index)
    "main": ("u1", "elev", "T1", "n1", ("tau_g", "a1", "b1", "I_elev", "B_elev"), 0),
    "side": ("u2", "azim", "T2", "n2", ("tau_gext", "a2", "b2", "I_azim", "B_azim"), 2),
}


def config_for(motor: str, n: int) -> ce150.Config:
    if motor == "main":
        return ce150.Config(n1=n, fix_azim=True)
    return ce150.Config(n2=n, fix_elev=True, inclined=True)


class MotorDynamics(Experiment):
    name = "motor-dynamics"
    summary = "motor time constant and lag order from a command step"
    table_columns = ("t",)
    options = (
        Option("motor", str, "main", "main motor (u1, elevation) or side motor (u2, inclined "
               "azimuth)", choices=("main", "side")),
        Option("order", str, "both", "lag order 1, 2, or both compared by AIC",
               choices=("1", "2", "both")),
        Option("shooting", str, "auto", "single or multiple shooting (auto: single, lifted to "
               "multiple when that fails)", choices=("auto", "single", "multiple")),
    )

    def needs(self, options):
        return SETUP[options["motor"]][4]

    def uses(self, options):
        a = SETUP[options["motor"]][1]
        return (f"k_{a}", f"y_{a}0")

    def gives(self, options):
        _, _, T, n, _, _ = SETUP[options["motor"]]
        return (ParamSpec(T, "s", "motor lag time constant"), ParamSpec(n, "1", "lag order"))

    def _fit(self, records, upstream, options, init):
        cmd, axis, Tkey, nkey, needs, si = SETUP[options["motor"]]
        rec = self.one_record(records, "step record")
        t = check_uniform(rec)
        base = self.upstream_values(upstream, options)
        u = input_signal(rec, cmd)
        if np.ptp(u) < 1e-6:
            raise InputError(f"{rec.label}: '{cmd}' never changes: motor-dynamics needs a step")
        y, vals, yunit = measured_output(rec, axis, base, self.name)
        vals = ce150.complete(vals)
        if options["motor"] == "side":
            vals["K_r"] = 0.0
        psi = angle(y, axis, vals)
        U = np.zeros((t.size, 2))
        U[:, 0 if cmd == "u1" else 1] = u
        x0 = np.zeros(len(ce150.STATES))
        x0[si] = psi[0]
        lag = [4, 5] if cmd == "u1" else [6, 7]
        x0[lag] = u[0]
        if cmd == "u1":
            x0[8] = u[0]
        free = [False] * len(ce150.STATES)
        free[si] = free[si + 1] = True
        orders = [1, 2] if options["order"] == "both" else [int(options["order"])]
        fits, warns = {}, []
        for n in orders:
            cfg = config_for(options["motor"], n)
            grid = np.logspace(np.log10(0.02), np.log10(3.0), 25)
            which = 0 if axis == "elev" else 1
            costs = [simulate_cost({**vals, Tkey: T}, t, U, x0, cfg, y, which) for T in grid]
            T0 = init.get(Tkey, float(grid[int(np.argmin(costs))]))
            prob = GreyBoxProblem(ce150.ode(cfg), ce150.output(cfg, (which,)), ce150.PARAMS,
                                  {**vals, Tkey: T0}, [Tkey], ce150.UNITS,
                                  [GreyBoxRecord(t, U, y[:, None], x0, free, rec.label)],
                                  lower={Tkey: 1e-4}, state_names=ce150.STATES,
                                  state_units=ce150.STATE_UNITS,
                                  upstream_se=upstream_stderrs(upstream, needs + self.uses(options)))
            g = fit_greybox(prob, shooting=options["shooting"])
            if not g.result.success:
                warns.append(f"order {n}: the fit did not converge ({g.solver_status})")
                continue
            fits[n] = (g, T0)
        if not fits:
            raise FitError("motor-dynamics: no order could be fitted; check the step record "
                           "and the upstream body parameters")
        best = min(fits, key=lambda n: fits[n][0].result.aic)
        g, T0 = fits[best]
        res = g.result
        if res.at_bound:
            raise FitError(f"motor-dynamics: {Tkey} at its bound: the step does not show the "
                           "motor lag (too slow a sample rate, or no step in the record)")
        bad = [w for w in res.identifiability.warnings if Tkey in w]
        if bad:
            raise FitError("motor-dynamics: " + "; ".join(bad))
        i = res.names.index(Tkey)
        params = {Tkey: Parameter(float(res.values[i]), "s", float(res.stderr[i]), self.name),
                  nkey: Parameter(float(best), "1", None, self.name)}
        figs, d, w = fit_figures("step", [(t, y, g.predictions[0][:, 0], u)],
                                 f"y_{axis}" if yunit == "MU" else axis, yunit, [cmd], res)
        diags = {**fit_diagnostics(res), **d, "shooting": g.shooting, "start_T": T0,
                 "aic_by_order": {str(n): f[0].result.aic for n, f in fits.items()},
                 f"{Tkey}_by_order": {str(n): float(f[0].result.values[f[0].result.names.index(Tkey)])
                                      for n, f in fits.items()}}
        notes = []
        if len(fits) > 1:
            other = [n for n in fits if n != best][0]
            notes.append(f"lag order {best} preferred by AIC ({fits[best][0].result.aic:.1f} against "
                         f"{fits[other][0].result.aic:.1f} for order {other})")
        table = Table("orders", ["order", f"{Tkey} [s]", "stderr [s]", "AIC", "RMSE"],
                      [[n, float(f[0].result.values[f[0].result.names.index(Tkey)]),
                        float(f[0].result.stderr[f[0].result.names.index(Tkey)]),
                        f[0].result.aic, f[0].result.rmse] for n, f in fits.items()])
        used = {k: upstream.get(k) for k in needs + self.uses(options) if k in upstream}
        return ExperimentResult(self.name, params, diags, warnings=warns + w, notes=notes,
                                figures=figs, tables=[table], upstream_used=used)
