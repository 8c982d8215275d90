"""Principal moments of inertia in a plane (Mohr circle) → I_xy, I_max, I_min, alpha.

From I_x, I_y and moments I_L measured about axes at known angles θ in the plane,

    I_L = I_x·cos²θ + I_y·sin²θ − 2·I_xy·sinθ·cosθ,

I_xy is the least-squares slope through the origin of I_L − I_x·cos²θ − I_y·sin²θ against
−2·sinθ·cosθ. Then I_max,min = (I_x + I_y)/2 ± √(((I_x − I_y)/2)² + I_xy²) and the principal
axis angle α with tan 2α = −2·I_xy/(I_x − I_y). Standard errors by the delta method from I_xy
(and I_x, I_y when their files or metadata carry ``I_x_stderr``, ``I_y_stderr``).
Table columns ``theta`` (angle; ``[deg]`` converted) and ``I_L``; ``I_x``, ``I_y`` as
metadata, columns, or parameters from ``--params``.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, ParamSpec, fit_diagnostics
from heli_id.report.figures import Figure, Series
from heli_id.solvers import linear_lsq
from heli_id.solvers.uncertainty import delta_method
from heli_id.io.params import Parameter


class PrincipalInertia(Experiment):
    name = "principal-inertia"
    rig_kind = "twin-rotor"
    summary = "product of inertia and principal axes (Mohr circle)"
    listing = 170                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "mohr": ("heli-id fit principal-inertia {T}principal_inertia.csv -o mohr.toml",
                 ()),
    }
    time_series = False
    table_columns = ("theta", "I_L")

    def gives(self, options):
        return (ParamSpec("I_xy", "kg*m^2", "product of inertia"),
                ParamSpec("I_max", "kg*m^2", "largest principal moment"),
                ParamSpec("I_min", "kg*m^2", "smallest principal moment"),
                ParamSpec("alpha", "rad", "principal axis angle"))

    def _get(self, rec, upstream, key):
        if rec.has(key):
            v = rec.signal(key)
            return float(v[0]), 0.0
        if rec.has_meta(key):
            return rec.meta_float(key), rec.meta_float(f"{key}_stderr", 0.0)
        if key in upstream:
            p = upstream.get(key)
            return p.value, p.stderr or 0.0
        raise InputError(f"{rec.label}: needs '{key}' (metadata, column, or --params); "
                         f"--set {key}=VALUE")

    def _fit(self, records, upstream, options, init):
        th = np.concatenate([r.signal("theta") for r in records])
        IL = np.concatenate([r.signal("I_L") for r in records])
        (Ix, Ix_se), (Iy, Iy_se) = (self._get(records[0], upstream, k) for k in ("I_x", "I_y"))
        x = -2 * np.sin(th) * np.cos(th)
        if np.all(np.abs(x) < 1e-9):
            raise InputError(f"{records[0].label}: every axis is along x or y: I_xy is not "
                             "identifiable (measure about an oblique axis)")
        y = IL - Ix * np.cos(th) ** 2 - Iy * np.sin(th) ** 2
        if th.size >= 2:
            fit = linear_lsq(x[:, None], y, ["I_xy"], ["kg*m^2"])
            Ixy, Ixy_se = float(fit.values[0]), float(fit.stderr[0])
            diags = fit_diagnostics(fit)
        else:
            Ixy, Ixy_se = float(y[0] / x[0]), float("nan")
            diags = {"note": "one oblique measurement: no residual, no standard error"}

        def core(x):
            a, b, c = x
            mean, R = (a + b) / 2, math.sqrt(((a - b) / 2) ** 2 + c * c)
            return np.array([mean + R, mean - R, 0.5 * math.atan2(-2 * c, a - b)])
        scale = max(abs(Ix), abs(Iy), 1e-30)
        S = np.diag([Ix_se ** 2, Iy_se ** 2, Ixy_se ** 2 if np.isfinite(Ixy_se) else 0.0])
        v, cov = delta_method(core, [Ix, Iy, Ixy], S, steps=[1e-7 * scale] * 3)
        se = np.sqrt(np.diag(cov))
        params = {"I_xy": Parameter(Ixy, "kg*m^2", Ixy_se if np.isfinite(Ixy_se) else None,
                                    self.name)}
        for k, val, s, u in zip(("I_max", "I_min", "alpha"), v, se, ("kg*m^2", "kg*m^2", "rad")):
            params[k] = Parameter(float(val), u, float(s) if np.isfinite(Ixy_se) else None,
                                  self.name)
        diags.update({"alpha_deg": math.degrees(v[2]), "I_x": Ix, "I_y": Iy})
        tt = np.linspace(0, math.pi, 181)
        curve = Ix * np.cos(tt) ** 2 + Iy * np.sin(tt) ** 2 - 2 * Ixy * np.sin(tt) * np.cos(tt)
        figs = [Figure("moment_vs_angle", "θ [rad]", "I_L [kg·m²]",
                       [Series(th, IL, "measured", "points"), Series(tt, curve, "fitted")],
                       caption=f"moment about an axis at θ; principal axis at "
                               f"{math.degrees(v[2]):.2f}°")]
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                figures=figs)
