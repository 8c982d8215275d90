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
metadata and the logged angle, whose settled part is averaged. g = 9.81 m/s² unless given.
Standard errors include the calibration's uncertainty when raw angles are used.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Figure, Option, ParamSpec,
                                      Series, Table, angle_from_record, fit_diagnostics,
                                      params_from_fit, propagate_upstream)
from heli_id.fitting import nonlinear_lsq
from heli_id.fitting.residuals import fit_percent
from heli_id.fitting.steady import settle_segment


class GravityTorque(Experiment):
    name = "gravity-torque"
    summary = "gravity torque from rest angles with extra masses"
    table_columns = ("delta_m", "l0")
    time_series = False
    options = (
        Option("axis", str, "elev", "elevation (tau_g) or inclined azimuth (tau_gext)",
               choices=("elev", "azim")),
    )

    def key(self, options):
        return "tau_g" if options["axis"] == "elev" else "tau_gext"

    def uses(self, options):
        a = options["axis"]
        return (f"k_{a}", f"y_{a}0")

    def gives(self, options):
        return (ParamSpec(self.key(options), "N*m",
                          "gravity torque amplitude" + ("" if options["axis"] == "elev"
                                                        else " of the inclined azimuth")),)

    # ---------------------------------------------------------------- trials
    def _trials(self, records, axis, calib):
        """Arrays M [N·m], alpha0 [rad], psi [rad], and a flag: angles were raw."""
        M, A, P, raw_any, src = [], [], [], False, []
        for rec in records:
            g = rec.meta_float("g", 9.81)
            gf = math.sin(rec.meta_float("incline", math.pi / 2)) if axis == "azim" else 1.0
            if "delta_m" in rec.columns:
                dm = rec.signal("delta_m")
                l0 = rec.value_per_row("l0", hint="lever length of the extra mass, m")
                a0 = rec.value_per_row("alpha0", math.pi / 2)
                psi, raw = angle_from_record(rec, axis, calib)
                for i in range(rec.n):
                    M.append(dm[i] * g * gf * l0[i]); A.append(a0[i]); P.append(psi[i])
                    src.append(f"{rec.label} {rec.line_of(i)}")
            else:
                dm = rec.meta_float("delta_m", hint="extra mass of this trial, kg")
                l0 = rec.meta_float("l0", hint="lever length of the extra mass, m")
                a0 = rec.meta_float("alpha0", math.pi / 2)
                psi, raw = angle_from_record(rec, axis, calib)
                if "t" in rec.columns:
                    start, _, reason = settle_segment(rec.signal("t"), psi)
                    if reason:
                        raise InputError(f"{rec.label}: the rest angle {reason}")
                    psi = psi[start:]
                M.append(dm * g * gf * l0); A.append(a0); P.append(float(np.mean(psi)))
                src.append(rec.label)
            raw_any |= raw
        return np.array(M), np.array(A), np.array(P), raw_any, src

    @staticmethod
    def rest_angle(tau, M, alpha0):
        """ψ(τ) = atan2(M·sin α0, τ + M·cos α0), written so that a complex τ (complex-step
        derivatives) passes through: arctan of the ratio plus the quadrant correction."""
        num = M * np.sin(alpha0)
        den = tau + M * np.cos(alpha0)
        den = np.where(np.real(den) == 0, 1e-300, den)
        base = np.arctan(num / den)
        return base + np.pi * (np.real(den) < 0) * np.where(np.real(num) >= 0, 1.0, -1.0)

    def _estimate(self, M, A, P, init=None):
        x = np.sin(P)
        yv = M * np.sin(A - P)
        if not np.any(np.abs(x) > 0):
            raise InputError("gravity-torque: every trial rests at angle 0: add extra masses "
                             "that tilt the body")
        tau_lin = float(x @ yv / (x @ x))
        start = init if init is not None else tau_lin
        if not start > 0:
            start = float(np.median(np.abs(yv[np.abs(x) > 0] / x[np.abs(x) > 0])))
        fit = nonlinear_lsq(lambda th: P - self.rest_angle(th[0], M, A), [start],
                            [self._key], ["N*m"], bounds=([1e-12], [np.inf]))
        return fit, tau_lin

    def _fit(self, records, upstream, options, init):
        axis = options["axis"]
        self._key = key = self.key(options)
        calib_keys = self.uses(options)
        calib = ({k: upstream.value(k) for k in calib_keys}
                 if all(k in upstream for k in calib_keys) else None)
        M, A, P, raw, src = self._trials(records, axis, calib)
        if M.size < 2:
            raise InputError(f"{records[0].label}: {M.size} trial(s): too few to estimate "
                             f"{key} with a standard error (give several masses, ≥ 3)")
        warns = []
        if M.size < 3:
            warns.append("only two trials: the manual asks for several different masses")
        fit, tau_lin = self._estimate(M, A, P, init.get(key))
        if not fit.success:
            raise FitError(f"gravity-torque: the fit did not converge ({fit.message})")
        if fit.at_bound:
            raise FitError(f"gravity-torque: {key} ran to its bound 0: check the sign of l0 "
                           "and alpha0 against the rest angles")
        extra = None
        used = {}
        if raw:
            used = {k: upstream.get(k) for k in calib_keys}

            def core(vals):
                P2 = self._trials(records, axis, vals)[2]
                return self._estimate(M, A, P2, fit.values[0])[0].values
            extra = propagate_upstream(core, used)
        from heli_id.experiments.dynamic import profile_figures
        from heli_id.fitting.profiles import profile

        profile(lambda th: P - self.rest_angle(th[0], M, A), fit)
        params = params_from_fit(fit, self.name, extra)
        pred = self.rest_angle(fit.values[0], M, A)
        diags = {**fit_diagnostics(fit, extra), "tau_linear": tau_lin,
                 "rmse_rad": float(np.sqrt(np.mean((P - pred) ** 2))),
                 "fit_percent": fit_percent(P, pred), "n_trials": int(M.size)}
        sym = "φ" if axis == "azim" else "ψ"
        order = np.argsort(M)
        mm = np.linspace(min(0.0, M.min()), M.max(), 100)
        figs = [
            Figure("balance", f"sin {sym} [1]", f"Δm·g·l0·sin(α0 − {sym}) [N·m]",
                   [Series(np.sin(P), M * np.sin(A - P), "trials", "points"),
                    Series(np.sort(np.r_[0, np.sin(P)]), fit.values[0] * np.sort(np.r_[0, np.sin(P)]),
                           f"slope {key} = {fit.values[0]:.4g} N·m")],
                   caption="torque balance of the trials (manual 3.2)"),
            Figure("rest_angle", "extra-mass torque Δm·g·l0 [N·m]", f"rest angle {sym} [rad]",
                   [Series(M, P, "measured", "points"),
                    Series(mm, self.rest_angle(fit.values[0], mm, np.median(A)),
                           "fitted balance")] if np.ptp(A) == 0 else
                   [Series(M, P, "measured", "points"), Series(M[order], pred[order],
                                                                "fitted", "points")],
                   caption="rest angle against the extra-mass torque"),
            Figure("residuals", "extra-mass torque Δm·g·l0 [N·m]", "residual [rad]",
                   [Series(M, P - pred, "residual", "points")], caption="rest-angle residuals"),
        ] + profile_figures(fit, {key: "N*m"})
        table = Table("trials", ["source", "Δm·g·l0 [N·m]", "α0 [rad]", f"{sym} [rad]",
                                 "residual [rad]"],
                      [[s, float(m), float(a), float(p), float(r)]
                       for s, m, a, p, r in zip(src, M, A, P, P - pred)])
        return ExperimentResult(self.name, params, diags, warnings=warns, figures=figs,
                                tables=[table], upstream_used=used)
