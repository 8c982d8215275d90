"""Gravity torque (CE150 manual 3.2) → tau_g [N·m] (or tau_gext with ``--axis azim``).

Motors off. An extra mass Δm on a lever l0 whose direction makes the angle α0 with the
body's centre-of-gravity line tilts the body to a new rest angle ψ. Torque balance:

    τg·sin ψ = M·sin(α0 − ψ),     M = Δm·g·l0

The manual's estimate is the least-squares slope through the origin of M·sin(α0 − ψ)
against sin ψ (reported as ``tau_g_linear``). The measured quantity, however, is ψ (the
encoder), so the estimate reported is the output-error fit that puts the noise where it is:
solving the balance for the rest angle,

    ψ(τg) = atan2(M·sin α0, τg + M·cos α0),

τg minimises Σ (ψ_i − ψ(τg))², started from the manual's slope. Several trials with
different Δm and l0 are required (the manual insists on it); three at least.

Azimuth (``--axis azim``): the rig is tilted so that the azimuth axis is inclined by
``incline`` from the vertical (default π/2); gravity acts with g·sin(incline) and the same
balance in φ gives τgext.

Inputs: a table, one row per trial, with ``delta_m`` [kg], ``l0`` [m], ``alpha0`` [rad]
(a column, or one metadata value; π/2 if neither) and ``y_elev`` (raw, needs the calibration)
or ``elev`` [rad]; or one record per trial with ``delta_m``, ``l0`` (``alpha0``) in its
metadata and the logged angle, whose settled part is averaged. g from the metadata, else 9.81 m/s².
Standard errors include the calibration's uncertainty when raw angles are used.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics, params_from_fit, propagate_upstream)
from heli_id.experiments.ce150.common import (OTHER_AXIS, angle_from_record, extra_mass_torque,
                                              require_axis)
from heli_id.solvers import nonlinear_lsq
from heli_id.solvers.metrics import fit_percent
from heli_id.solvers.signals.steady import settle_segment
from heli_id.report.figures import Figure, Series, Table, cost_figures


class Trials(NamedTuple):
    M: np.ndarray          # extra-mass torque amplitude Δm·g·l0 [N·m]
    alpha0: np.ndarray     # lever direction [rad]
    angle: np.ndarray      # rest angle [rad]
    raw: bool              # angles came from raw encoder outputs (calibration used)
    source: list[str]


def rest_angle(tau, M, alpha0):
    """ψ(τ) = atan2(M·sin α0, τ + M·cos α0), written so that a complex τ (complex-step
    derivatives) passes through: arctan of the ratio plus the quadrant correction."""
    num = M * np.sin(alpha0)
    den = tau + M * np.cos(alpha0)
    den = np.where(np.real(den) == 0, 1e-300, den)
    base = np.arctan(num / den)
    return base + np.pi * (np.real(den) < 0) * np.where(np.real(num) >= 0, 1.0, -1.0)


def trials(records, axis: str, calib) -> Trials:
    """One trial per table row, or per record (its settled angle averaged)."""
    M, A, P, raw_any, src = [], [], [], False, []
    for rec in records:
        psi, raw = angle_from_record(rec, axis, calib)
        m = extra_mass_torque(rec, axis, required=True,
                              lever_hint="lever length of the extra mass, m")
        a0 = rec.value_per_row("alpha0", math.pi / 2)
        if "delta_m" in rec.columns:
            M.extend(m); A.extend(a0); P.extend(psi)
            src.extend(f"{rec.label} {rec.line_of(i)}" for i in range(rec.n))
        else:
            if "t" in rec.columns:
                start, _, reason = settle_segment(rec.signal("t"), psi)
                if reason:
                    raise InputError(f"{rec.label}: the rest angle {reason}")
                psi = psi[start:]
            M.append(m[0]); A.append(a0[0]); P.append(float(np.mean(psi)))
            src.append(rec.label)
        raw_any |= raw
    return Trials(np.array(M), np.array(A), np.array(P), raw_any, src)


def estimate(tr: Trials, key: str, start: float | None = None):
    """(output-error fit of τ, the manual's slope through the origin)."""
    x = np.sin(tr.angle)
    yv = tr.M * np.sin(tr.alpha0 - tr.angle)
    if not np.any(np.abs(x) > 0):
        raise InputError("gravity-torque: every trial rests at angle 0: add extra masses "
                         "that tilt the body")
    tau_lin = float(x @ yv / (x @ x))
    start = start if start is not None else tau_lin
    if not start > 0:
        start = float(np.median(np.abs(yv[np.abs(x) > 0] / x[np.abs(x) > 0])))
    fit = nonlinear_lsq(lambda th: tr.angle - rest_angle(th[0], tr.M, tr.alpha0), [start],
                        [key], ["N*m"], bounds=([1e-12], [np.inf]))
    return fit, tau_lin


class GravityTorque(Experiment):
    name = "gravity-torque"
    rig_kind = "ce150"
    summary = "gravity torque tau_g (or tau_gext, --axis azim) from extra masses"
    uses_init = True
    listing = 20                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "grav": ("heli-id fit gravity-torque {C}gravity_torque.csv --params cal.toml -o "
                 "grav.toml",
                 ("cal",)),
        "grav_azim": ("heli-id fit gravity-torque {C}gravity_torque_azim.csv --axis azim "
                      "--params cal.toml -o grav_azim.toml",
                      ("cal",)),
    }
    table_columns = ("delta_m", "l0")
    time_series = False
    options = (
        Option("axis", str, "elev", "elevation (tau_g) or inclined azimuth (tau_gext)",
               choices=("elev", "azim")),
    )

    def key(self, options):
        return "tau_g" if options["axis"] == "elev" else "tau_gext"

    def check_record(self, record, options):
        require_axis(record, options["axis"], OTHER_AXIS[options["axis"]])

    def uses(self, options):
        a = options["axis"]
        return (f"k_{a}", f"y_{a}0")

    def gives(self, options):
        return (ParamSpec(self.key(options), "N*m",
                          "gravity torque amplitude" + ("" if options["axis"] == "elev"
                                                        else " of the inclined azimuth")),)

    def _fit(self, records, upstream, options, init):
        axis, key = options["axis"], self.key(options)
        calib_keys = self.uses(options)
        calib = ({k: upstream.value(k) for k in calib_keys}
                 if all(k in upstream for k in calib_keys) else None)
        tr = trials(records, axis, calib)
        if tr.M.size < 2:
            raise InputError(f"{records[0].label}: {tr.M.size} trial(s): too few to estimate "
                             f"{key} with a standard error (give several masses, ≥ 3)")
        warns = ["only two trials: the manual asks for several different masses"] \
            if tr.M.size < 3 else []
        fit, tau_lin = estimate(tr, key, init.get(key))
        if not fit.success:
            raise FitError(f"gravity-torque: the fit did not converge ({fit.message})")
        if fit.at_bound:
            raise FitError(f"gravity-torque: {key} ran to its bound 0: check the sign of l0 "
                           "and alpha0 against the rest angles")
        extra, used = None, {}
        if tr.raw:
            used = {k: upstream.get(k) for k in calib_keys}
            extra = propagate_upstream(
                lambda vals: estimate(trials(records, axis, vals), key, fit.values[0])[0].values,
                used)
        pred = rest_angle(fit.values[0], tr.M, tr.alpha0)
        diags = {**fit_diagnostics(fit, extra), "tau_linear": tau_lin,
                 "rmse_rad": float(np.sqrt(np.mean((tr.angle - pred) ** 2))),
                 "fit_percent": fit_percent(tr.angle, pred), "n_trials": int(tr.M.size)}

        def profiles():
            from heli_id.solvers.profiles import profile

            return cost_figures(profile(lambda th: tr.angle - rest_angle(th[0], tr.M, tr.alpha0),
                                        fit), {key: "N*m"})
        return ExperimentResult(experiment=self.name,
                                parameters=params_from_fit(fit, self.name, extra),
                                diagnostics=diags,
                                warnings=warns, figures=figures(tr, fit.values[0], key, axis),
                                tables=[trial_table(tr, pred, axis)], upstream_used=used,
                                deferred=[profiles])


def figures(tr: Trials, tau: float, key: str, axis: str) -> list[Figure]:
    M, A, P = tr.M, tr.alpha0, tr.angle
    pred = rest_angle(tau, M, A)
    sym = "φ" if axis == "azim" else "ψ"
    order = np.argsort(M)
    mm = np.linspace(min(0.0, M.min()), M.max(), 100)
    sx = np.sort(np.r_[0, np.sin(P)])
    rest = ([Series(M, P, "measured", "points"),
             Series(mm, rest_angle(tau, mm, np.median(A)), "fitted balance")]
            if np.ptp(A) == 0 else
            [Series(M, P, "measured", "points"), Series(M[order], pred[order], "fitted", "points")])
    return [
        Figure("balance", f"sin {sym} [1]", f"Δm·g·l0·sin(α0 − {sym}) [N·m]",
               [Series(np.sin(P), M * np.sin(A - P), "trials", "points"),
                Series(sx, tau * sx, f"slope {key} = {tau:.4g} N·m")],
               caption="torque balance of the trials (manual 3.2)"),
        Figure("rest_angle", "extra-mass torque Δm·g·l0 [N·m]", f"rest angle {sym} [rad]", rest,
               caption="rest angle against the extra-mass torque"),
        Figure("residuals", "extra-mass torque Δm·g·l0 [N·m]", "residual [rad]",
               [Series(M, P - pred, "residual", "points")], caption="rest-angle residuals"),
    ]


def trial_table(tr: Trials, pred: np.ndarray, axis: str) -> Table:
    sym = "φ" if axis == "azim" else "ψ"
    return Table("trials", ["source", "Δm·g·l0 [N·m]", "α0 [rad]", f"{sym} [rad]",
                            "residual [rad]"],
                 [[s, float(m), float(a), float(p), float(r)]
                  for s, m, a, p, r in zip(tr.source, tr.M, tr.alpha0, tr.angle, tr.angle - pred)])
