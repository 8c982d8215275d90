"""Thrust curve of a twin-rotor propeller → thrust_* coefficients.

Thrust F [N] measured against PWM duty u [%] (load cells). Three models, each fitted by
least squares with standard errors, compared by AICc (AIC with the small-sample correction
2k(k+1)/(n−k−1), as a thrust table has a handful of points):

    proportional  F = k·u
    affine        F = c0 + c1·u
    quadratic     F = q0 + q1·u + q2·u²

``--direction thrust`` fits F(u); ``--direction duty`` fits u(F), what a controller needs to
turn a demanded thrust into a duty (the paper's 46.9345 %/N is the proportional u(F)).
Every model's parameters are reported (``thrust_<model>_<coef>``); the preferred model is said.
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec
from heli_id.report.figures import Figure, Series, Table
from heli_id.solvers import linear_lsq
from heli_id.io.params import Parameter

MODELS = {"proportional": ["k"], "affine": ["c0", "c1"], "quadratic": ["q0", "q1", "q2"]}


def design(x, model):
    if model == "proportional":
        return x[:, None]
    if model == "affine":
        return np.column_stack([np.ones_like(x), x])
    return np.column_stack([np.ones_like(x), x, x * x])


class ThrustCurve(Experiment):
    name = "thrust-curve"
    rig_kind = "twin-rotor"
    summary = "thrust against PWM duty (models compared by AICc)"
    listing = 180                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "thrust": ("heli-id fit thrust-curve {T}thrust_pwm.csv --direction duty -o thrust.toml",
                   ()),
    }
    time_series = False
    table_columns = ("pwm", "thrust")
    options = (
        Option("direction", str, "thrust", "fit thrust F(u) or duty u(F)",
               choices=("thrust", "duty")),
    )

    def _units(self, direction):
        return ("N", "%") if direction == "thrust" else ("%", "N")

    def gives(self, options):
        yu, xu = self._units(options["direction"])
        units = {"k": f"{yu}/{xu}", "c0": yu, "c1": f"{yu}/{xu}", "q0": yu, "q1": f"{yu}/{xu}",
                 "q2": f"{yu}/{xu}^2"}
        return tuple(ParamSpec(f"thrust_{m}_{c}", units[c], f"{m} model coefficient {c}")
                     for m, cs in MODELS.items() for c in cs)

    def _fit(self, records, upstream, options, init):
        u = np.concatenate([r.signal("pwm") for r in records])
        F = np.concatenate([r.signal("thrust") for r in records])
        if u.size < 4:
            raise InputError(f"{records[0].label}: {u.size} points: the three models need at "
                             "least 4 (for standard errors of the quadratic)")
        x, y = (u, F) if options["direction"] == "thrust" else (F, u)
        yl, xl = ("F", "u") if options["direction"] == "thrust" else ("u", "F")
        units = {p.key: p.unit for p in self.gives(options)}
        params, rows, fits = {}, [], {}
        n = x.size
        for m, cs in MODELS.items():
            names = [f"thrust_{m}_{c}" for c in cs]
            f = linear_lsq(design(x, m), y, names, [units[k] for k in names])
            aicc = f.aicc
            fits[m] = (f, aicc)
            for nm, v, s in zip(names, f.values, f.stderr):
                params[nm] = Parameter(float(v), units[nm], float(s), self.name)
            rows.append([m, f.rmse, f.aic, aicc] + [f"{v:.6g} ± {s:.2g}" for v, s in
                                                    zip(f.values, f.stderr)])
        best = min(fits, key=lambda m: fits[m][1])
        yu, xu = self._units(options["direction"])
        xx = np.linspace(min(0.0, x.min()), x.max(), 100)
        figs = [Figure("curve", f"{xl} [{xu}]", f"{yl} [{yu}]",
                       [Series(x, y, "measured", "points")] +
                       [Series(xx, design(xx, m) @ fits[m][0].values, m,
                               "line" if m == best else "dashed") for m in MODELS],
                       caption=f"{yl}({xl}): the three models"),
                Figure("residuals", f"{xl} [{xu}]", f"residual [{yu}]",
                       [Series(x, y - design(x, m) @ fits[m][0].values, m, "points")
                        for m in MODELS], caption="residuals of each model")]
        diags = {"direction": options["direction"], "preferred": best,
                 "aicc": {m: v[1] for m, v in fits.items()},
                 "rmse": {m: v[0].rmse for m, v in fits.items()}, "n_points": int(n)}
        notes = [f"{best} preferred by AICc ({fits[best][1]:.2f}; "
                 + ", ".join(f"{m} {v[1]:.2f}" for m, v in fits.items() if m != best) + ")"]
        tables = [Table("models", ["model", f"RMSE [{yu}]", "AIC", "AICc", "coefficients"],
                        [r[:4] + [", ".join(r[4:])] for r in rows])]
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                notes=notes, figures=figs,
                                tables=tables)
