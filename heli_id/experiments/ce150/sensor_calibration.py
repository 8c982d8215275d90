"""Sensor calibration (CE150 manual 3.1) → k_elev, y_elev0, k_azim, y_azim0.

The incremental encoders are linear and have no dynamics (manual ch. 2):

    y = k·angle + y0          [y] = MU, [angle] = rad, [k] = MU/rad, [y0] = MU

Static points: the body held at known reference angles (protractor, inclinometer, known
full turns of the azimuth) while the raw output is logged. Straight-line least squares per
axis; the standard errors are s²(XᵀX)⁻¹ with s² from the residuals.

Inputs (one or several files; the points of all files are pooled per axis):
- a point table with columns ``axis`` (text ``elev`` or ``azim``), ``angle`` [rad] and ``y``;
- a point table with ``angle`` and ``y_elev`` (or ``y_azim``): the axis is the column's;
- a time series ``t``, ``angle``, ``y_elev`` (or ``y_azim``) with held segments: ``angle``
  is the reference, constant while held; the settled part of each held segment is averaged.

Assumptions: reference angles are exact (their error is much smaller than the encoder's
quantum); ψ = 0 is the rest position. The azimuth offset is fitted (``--azim-offset fit``)
or fixed at zero (``zero``: an incremental encoder reset at φ = 0).
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics, params_from_fit)
from heli_id.solvers import find_steady_levels, linear_lsq
from heli_id.solvers.metrics import fit_percent
from heli_id.io.params import Parameter
from heli_id.report.figures import Figure, Series, Table

AXES = ("elev", "azim")
# the largest reference angle each axis can be held at [rad]: beyond it, degrees were read
# as radians (the elevation cannot pass the vertical; the azimuth is turned a few times)
REACH = {"elev": math.pi / 2 * 1.1, "azim": 4 * math.pi * 1.05}


class SensorCalibration(Experiment):
    name = "sensor-calibration"
    rig_kind = "ce150"
    summary = "encoder gains and offsets (k_elev, y_elev0, k_azim, y_azim0)"
    listing = 10                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "cal": ("heli-id fit sensor-calibration {C}calibration.csv -o cal.toml",
                ()),
    }
    categorical = ("axis",)
    table_columns = ("angle",)
    time_series = False
    options = (
        Option("azim_offset", str, "fit", "fit the azimuth offset, or fix it at zero",
               choices=("fit", "zero")),
    )

    def gives(self, options):
        return (ParamSpec("k_elev", "MU/rad", "elevation encoder gain"),
                ParamSpec("y_elev0", "MU", "elevation output at psi = 0"),
                ParamSpec("k_azim", "MU/rad", "azimuth encoder gain"),
                ParamSpec("y_azim0", "MU", "azimuth output at phi = 0"))

    # ---------------------------------------------------------------- points
    def _points(self, records):
        pts = {a: ([], [], []) for a in AXES}   # angle, y, source label
        levels_used = []
        for rec in records:
            if rec.has("axis"):
                axis = rec.categorical("axis")
                ang, y = rec.signal("angle"), rec.signal("y")
                if dict(rec.stated).get("y", "MU") != "MU":
                    raise InputError(f"{rec.label}: column 'y [{dict(rec.stated)['y']}]': the "
                                     "CE150's encoder outputs are in machine units, 'y [MU]'")
                for i, (a, an, yy) in enumerate(zip(axis, ang, y)):
                    a = a.strip().lower()
                    if a not in AXES:
                        raise InputError(f"{rec.label}: column 'axis', {rec.line_of(i)}: "
                                         f"{a!r} is neither 'elev' nor 'azim'")
                    pts[a][0].append(an); pts[a][1].append(yy); pts[a][2].append(rec.label)
                continue
            cols = [a for a in AXES if rec.has(f"y_{a}")]
            if not cols:
                raise InputError(f"{rec.label}: needs columns 'axis', 'angle', 'y' or "
                                 "'angle' with 'y_elev'/'y_azim'")
            ang = rec.signal("angle")
            for a in cols:
                y = rec.signal(f"y_{a}")
                if "t" in rec.columns:
                    for lev in find_steady_levels(rec.signal("t"), ang, y):
                        if lev.settled:
                            pts[a][0].append(lev.u); pts[a][1].append(lev.y)
                            pts[a][2].append(rec.label)
                        levels_used.append([a, round(lev.u, 6), lev.n_used, lev.n_total,
                                            lev.reason or "settled"])
                else:
                    pts[a][0].extend(ang); pts[a][1].extend(y)
                    pts[a][2].extend([rec.label] * len(y))
        return {a: (np.array(v[0], float), np.array(v[1], float)) for a, v in pts.items()
                if v[0]}, levels_used

    def _fit(self, records, upstream, options, init):
        pts, levels = self._points(records)
        if not pts:
            raise InputError(f"{records[0].label}: no calibration points found")
        params, diags, figs, warns = {}, {}, [], []
        tables = []
        for axis, (ang, y) in pts.items():
            fixed_zero = axis == "azim" and options["azim_offset"] == "zero"
            need = 2 if fixed_zero else 3
            if ang.size < need:
                raise InputError(f"{records[0].label}: {ang.size} {axis} point(s), too few for "
                                 f"a line with standard errors (needs {need})")
            if np.max(np.abs(ang)) > REACH[axis]:
                reach = (f"{axis} reference angles reach {np.max(np.abs(ang)):g} rad "
                         f"({np.degrees(np.max(np.abs(ang))):.4g}°), beyond the CE150's nominal "
                         f"{axis} range (±{REACH[axis]:.3g} rad, ±{np.degrees(REACH[axis]):.4g}°)")
                if not all("angle" in r.labelled for r in records):
                    raise InputError(f"{records[0].label}: {reach}: degrees? name the column "
                                     "'angle [deg]'")
                warns.append(f"{reach}: the unit written in the header is believed; check the "
                             "reference angles (another rig, or a mislabelled unit)")
            if np.ptp(ang) == 0:
                raise InputError(f"{records[0].label}: every {axis} point is at the same "
                                 "angle: the gain is not identifiable; hold the body at several "
                                 "angles")
            names = [f"k_{axis}"] + ([] if fixed_zero else [f"y_{axis}0"])
            units = ["MU/rad"] + ([] if fixed_zero else ["MU"])
            X = ang[:, None] if fixed_zero else np.column_stack([ang, np.ones_like(ang)])
            fit = linear_lsq(X, y, names, units)
            if fit.ssr == 0 and fit.dof > 0:
                warns.append(f"{axis}: the points lie exactly on a line; the standard errors "
                             "are zero (quantised or synthetic data?)")
            params.update(params_from_fit(fit, self.name))
            yhat = X @ fit.values
            diags[axis] = {**fit_diagnostics(fit), "fit_percent": fit_percent(y, yhat),
                           "n_points": int(ang.size)}
            order = np.argsort(ang)
            figs.append(Figure(f"calibration_{axis}", f"{axis} reference angle [rad]",
                               f"y_{axis} [MU]",
                               [Series(ang, y, "measured", "points"),
                                Series(ang[order], yhat[order], "fitted line")],
                               caption=f"{axis} encoder calibration"))
            figs.append(Figure(f"calibration_{axis}_residuals", f"{axis} reference angle [rad]",
                               "residual [MU]", [Series(ang, y - yhat, "residual", "points")],
                               caption=f"{axis} calibration residuals"))
        if levels:
            tables.append(Table("held segments", ["axis", "angle [rad]", "samples used",
                                                  "samples", "state"], levels))
        diags["rmse"] = float(np.sqrt(np.mean(np.concatenate(
            [(y - (params[f"k_{a}"].value * ang + (params[f"y_{a}0"].value
                                                     if f"y_{a}0" in params else 0.0))) ** 2
             for a, (ang, y) in pts.items()]))))
        if "azim" in pts and options["azim_offset"] == "zero":
            params["y_azim0"] = Parameter(0.0, "MU", None, self.name)
        if not any(np.isfinite(p.stderr) for p in params.values() if p.stderr is not None):
            raise FitError("sensor-calibration: no standard error could be computed")
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, figures=figs,
                                tables=tables)
