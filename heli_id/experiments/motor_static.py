"""Motor static characteristic (CE150 manual 3.3) → a1, b1 (``--motor side``: a2, b2), or
the identifiable kappa1, s1 of the physical model.

Azimuth fixed. An extra mass Δm on the centre-of-gravity line at signed distance l0 stiffens
the pendulum, τg' = τg + Δm·g·l0, so the whole input range settles below the vertical. At
each steady state the propeller torque balances gravity,

    τ1(u1) = τg'·sin ψ,     ψ = (y_elev − yψ0)/kψ.

Models (``--model``):

- ``empirical`` (default, manual 3.3.2): τ = a·u·|u| + b·u, linear in (a, b).
- ``physical`` (manual 3.3.1): motor speed from a·ω² + b·ω = u, thrust torque τ = c·ω², so
  τ(u) = c/(2a²)·(b² + 2a·u − b·√(b² + 4a·u)). The map (a, b, c) → (k·a, √k·b, k·c) leaves
  τ(u) unchanged for every k > 0: only κ = c/a [N·m/MU] and s = b²/a [MU] are identifiable,
  τ(u) = (κ/2)·(s + 2u − √(s² + 4·s·u)) (odd extension for u < 0). The fit is in (κ, s); the
  symmetry of (a, b, c) is found numerically from the Jacobian and stated in the report.

Noise model: the encoder angle is what is measured, so the torque τ_obs = τg'·sin ψ carries
noise τg'·cos ψ·δψ; the fit is weighted by 1/(τg'·cos ψ)² with the residual variance
estimated from the data. Starting values for the physical model come from a
variable-projection scan over s (κ is linear for fixed s). Standard errors include the
uncertainty of τg and of the calibration (delta method).

Inputs: a steady-point table (``u1``, ``y_elev`` or ``elev``; Δm, l0 as metadata or
columns) or a staircase time series (``t``, ``u1``, ``y_elev``): the settled part of every step
is found and averaged, and the number of samples each level used is reported.
Side motor (manual 3.3.3): the azimuth axis is inclined, τgext plays the part of τg (from
``gravity-torque --axis azim``), ``u2`` steps with the main motor off, ``y_azim``/``azim``.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Figure, Option, ParamSpec,
                                      Series, Table, angle_from_record, fit_diagnostics,
                                      params_from_fit, propagate_upstream)
from heli_id.fitting import find_steady_levels, linear_lsq, nonlinear_lsq
from heli_id.fitting.identifiability import analyse
from heli_id.fitting.residuals import fit_percent

SETUPS = {  # motor: (input, axis, gravity key, suffix)
    "main": ("u1", "elev", "tau_g", "1"),
    "side": ("u2", "azim", "tau_gext", "2"),
}


def tau_physical(u, kappa, s):
    """τ(u) = sign(u)·(κ/2)·(s + 2|u| − √(s² + 4·s·|u|)) [N·m]."""
    au = np.abs(np.real(u)) if np.iscomplexobj(u) else np.abs(u)
    sg = np.sign(np.real(u)) if np.iscomplexobj(u) else np.sign(u)
    return sg * 0.5 * kappa * (s + 2 * au - np.sqrt(s * s + 4 * s * au))


def tau_abc(u, a, b, c):
    """The physical model in its original, non-identifiable parameters (a, b, c)."""
    au, sg = np.abs(u), np.sign(u)
    return sg * c / (2 * a * a) * (b * b + 2 * a * au - b * np.sqrt(b * b + 4 * a * au))


class MotorStatic(Experiment):
    name = "motor-static"
    summary = "propeller static characteristic tau(u) from steady angles"
    table_columns = ("u1",)
    options = (
        Option("motor", str, "main", "main motor (u1, elevation) or side motor (u2, "
               "inclined azimuth)", choices=("main", "side")),
        Option("model", str, "empirical", "empirical a*u|u| + b*u, or the physical model "
               "(identifiable kappa, s)", choices=("empirical", "physical")),
        Option("min_samples", int, 20, "fewest settled samples a staircase level must have"),
    )

    def needs(self, options):
        return (SETUPS[options["motor"]][2],)

    def uses(self, options):
        ax = SETUPS[options["motor"]][1]
        return (f"k_{ax}", f"y_{ax}0")

    def gives(self, options):
        sfx = SETUPS[options["motor"]][3]
        if options["model"] == "physical":
            return (ParamSpec(f"kappa{sfx}", "N*m/MU", "kappa = c/a of the physical model"),
                    ParamSpec(f"s{sfx}", "MU", "s = b^2/a of the physical model"))
        return (ParamSpec(f"a{sfx}", "N*m/MU^2", "quadratic coefficient of tau(u)"),
                ParamSpec(f"b{sfx}", "N*m/MU", "linear coefficient of tau(u)"))

    # ---------------------------------------------------------------- points
    def _points(self, records, options, upvals):
        uname, axis, gkey, _ = SETUPS[options["motor"]]
        U, PSI, TG, info = [], [], [], []
        for rec in records:
            g = rec.meta_float("g", 9.81)
            gf = math.sin(rec.meta_float("incline", math.pi / 2)) if axis == "azim" else 1.0
            psi, _ = angle_from_record(rec, axis, upvals if f"k_{axis}" in upvals else None)
            u = rec.signal(uname)
            if "delta_m" in rec.columns or "delta_m" in rec.meta:
                dm = rec.value_per_row("delta_m")
                l0 = rec.value_per_row("l0", hint="position of the extra mass on the "
                                       "centre-of-gravity line, m")
            else:
                dm = l0 = np.zeros(rec.n)
            tg = upvals[gkey] + dm * g * gf * l0
            if "t" in rec.columns:
                t = rec.signal("t")
                for lev in find_steady_levels(t, u, psi, min_samples=options["min_samples"]):
                    i = np.searchsorted(t, lev.t_end)
                    info.append({"source": rec.label, "u": lev.u, "angle": lev.y,
                                 "angle_se": lev.y_se, "n_used": lev.n_used,
                                 "n_total": lev.n_total, "t_start": lev.t_start,
                                 "t_end": lev.t_end, "settled": lev.settled,
                                 "reason": lev.reason})
                    if lev.settled:
                        U.append(lev.u); PSI.append(lev.y); TG.append(tg[min(i, rec.n - 1)])
            else:
                for i in range(rec.n):
                    U.append(u[i]); PSI.append(psi[i]); TG.append(tg[i])
                    info.append({"source": f"{rec.label} {rec.line_of(i)}", "u": float(u[i]),
                                 "angle": float(psi[i]), "n_used": 1, "n_total": 1,
                                 "settled": True})
        return np.array(U), np.array(PSI), np.array(TG), info

    # -------------------------------------------------------------- estimate
    def _estimate(self, U, PSI, TG, model, names, init=None):
        tau = TG * np.sin(PSI)
        w = 1.0 / np.maximum((TG * np.cos(PSI)) ** 2, 1e-12)
        if model == "empirical":
            X = np.column_stack([U * np.abs(U), U])
            return linear_lsq(X, tau, names, ["N*m/MU^2", "N*m/MU"], weights=w,
                              method="weighted linear least squares"), tau, w, None
        sw = np.sqrt(w)
        umax = float(np.max(np.abs(U)))
        if init and all(n in init for n in names):
            x0 = [init[names[0]], init[names[1]]]
        else:
            # variable projection: for fixed s the torque is linear in kappa
            best = (np.inf, 1.0, 1.0)
            for s in np.logspace(-4, 2, 121) * umax:
                f = tau_physical(U, 1.0, s)
                den = (sw * f) @ (sw * f)
                if den <= 0:
                    continue
                kappa = ((sw * f) @ (sw * tau)) / den
                r = sw * (tau - kappa * f)
                if r @ r < best[0] and kappa > 0:
                    best = (r @ r, kappa, s)
            x0 = [init.get(names[0], best[1]) if init else best[1],
                  init.get(names[1], best[2]) if init else best[2]]
        def resid(th):
            return sw * (tau - tau_physical(U, th[0], th[1]))
        fit = nonlinear_lsq(resid, x0, names, ["N*m/MU", "MU"],
                            bounds=([1e-12, 1e-12], [np.inf, np.inf]))
        return fit, tau, w, resid

    def _symmetry_note(self, U, kappa, s, sfx):
        """Find the null direction of the (a, b, c) Jacobian numerically and name it."""
        a, b, c = 1.0, math.sqrt(s), kappa
        h = 1e-20
        J = np.column_stack([
            np.imag(tau_abc(U.astype(complex), a + 1j * h, b, c)) / h,
            np.imag(tau_abc(U.astype(complex), a, b + 1j * h, c)) / h,
            np.imag(tau_abc(U.astype(complex), a, b, c + 1j * h)) / h,
        ])
        ident = analyse(J, ["a", "b", "c"], np.array([a, b, c]))
        _, sv, Vt = np.linalg.svd(J * np.array([a, b, c]), full_matrices=False)
        v = Vt[-1] / np.linalg.norm(Vt[-1])
        family = np.array([1.0, 0.5, 1.0])   # d/dk (k·a, √k·b, k·c) at k = 1, relative
        align = abs(v @ family) / np.linalg.norm(family)
        return ident, float(sv[-1] / sv[0]), float(align)

    def _fit(self, records, upstream, options, init):
        uname, axis, gkey, sfx = SETUPS[options["motor"]]
        model = options["model"]
        names = [p.key for p in self.gives(options)]
        keys = [gkey] + [k for k in self.uses(options) if k in upstream]
        upvals = {k: upstream.value(k) for k in keys}
        U, PSI, TG, info = self._points(records, options, upvals)
        warns = []
        unsettled = [i for i in info if not i["settled"]]
        for i in unsettled:
            warns.append(f"level u = {i['u']:.4g} MU in {i['source']} {i['reason']}: not used")
        if U.size < 3:
            raise InputError(f"{records[0].label}: {U.size} usable steady level(s), too few "
                             "for a two-parameter curve with standard errors (needs 3)")
        if np.unique(np.round(np.abs(U), 9)).size < 2:
            raise InputError(f"{records[0].label}: all levels at the same |{uname}|: the curve "
                             "is not identifiable; step the input over its range")
        if np.any(np.abs(U) > 1 + 1e-9):
            warns.append(f"{uname} exceeds the ±1 MU saturation of the rig")
        if np.any(np.abs(PSI) >= math.pi / 2):
            raise InputError(f"{records[0].label}: a steady angle reaches the vertical: add "
                             "extra mass (delta_m, l0) so every level settles below it")
        if model == "physical" and np.any(U < 0) and np.any(U > 0):
            warns.append("physical model fitted with its odd extension to negative inputs")
        fit, tau, w, resid = self._estimate(U, PSI, TG, model, names, init)
        if not fit.success:
            raise FitError(f"motor-static: the {model} fit did not converge ({fit.message}); "
                           "try --init or the empirical model")
        if fit.at_bound:
            raise FitError(f"motor-static: {', '.join(fit.at_bound)} ran to its bound 0: the "
                           f"data do not support the {model} model (try --model empirical)")
        if not fit.identifiability.identifiable:
            raise FitError("motor-static: " + "; ".join(fit.identifiability.warnings))

        used = {k: upstream.get(k) for k in keys}

        def core(vals):
            U2, P2, T2, _ = self._points(records, options, vals)
            return self._estimate(U2, P2, T2, model, names, dict(zip(names, fit.values)))[0].values

        extra = propagate_upstream(core, used)
        params = params_from_fit(fit, self.name, extra)
        if model == "empirical":
            pred = np.column_stack([U * np.abs(U), U]) @ fit.values
        else:
            pred = tau_physical(U, *fit.values)
        diags = {**fit_diagnostics(fit, extra), "fit_percent": fit_percent(tau, pred),
                 "levels": [{k: v for k, v in i.items() if k != "reason" or v} for i in info],
                 "n_levels": int(U.size)}
        notes = []
        # compare both models on the same weighted data (AIC)
        other = "physical" if model == "empirical" else "empirical"
        other_names = [p.key for p in self.gives({**options, "model": other})]
        try:
            ofit = self._estimate(U, PSI, TG, other, other_names)[0]
            diags["aic"] = {model: fit.aic, other: ofit.aic}
            better = model if fit.aic <= ofit.aic else other
            notes.append(f"AIC: {model} {fit.aic:.2f}, {other} {ofit.aic:.2f}; "
                         f"{better} is preferred")
        except Exception as e:  # the comparison is informative only
            diags["aic"] = {model: fit.aic}
            ofit = None
            warns.append(f"the {other} model could not be fitted for comparison ({e})")
        phys = fit if model == "physical" else ofit
        if phys is not None and np.all(np.isfinite(phys.values)):
            ident, rel_sv, align = self._symmetry_note(U, phys.values[0], phys.values[1], sfx)
            diags["physical_abc"] = {"relative_smallest_singular_value": rel_sv,
                                     "null_direction_alignment": align,
                                     "identifiable": ident.identifiable}
            if not ident.identifiable and align > 0.99:
                notes.append(f"physical model: a, b, c are only determined up to (k·a, √k·b, "
                             f"k·c) for any k > 0 (the Jacobian in (a, b, c) has a null "
                             f"direction, relative singular value {rel_sv:.1e}); only "
                             f"kappa{sfx} = c/a and s{sfx} = b²/a are identifiable")
        order = np.argsort(U)
        uu = np.linspace(U.min(), U.max(), 200)
        curves = [Series(U, tau, "steady levels", "points")]
        if model == "empirical":
            curves.append(Series(uu, fit.values[0] * uu * np.abs(uu) + fit.values[1] * uu,
                                 "empirical a·u|u| + b·u"))
            if ofit is not None:
                curves.append(Series(uu, tau_physical(uu, *ofit.values), "physical (κ, s)",
                                     "dashed"))
        else:
            curves.append(Series(uu, tau_physical(uu, *fit.values), "physical (κ, s)"))
            if ofit is not None:
                curves.append(Series(uu, ofit.values[0] * uu * np.abs(uu) + ofit.values[1] * uu,
                                     "empirical", "dashed"))
        if resid is not None:
            from heli_id.fitting.profiles import profile

            profile(resid, fit, bounds=([1e-12, 1e-12], [np.inf, np.inf]))
        from heli_id.experiments.dynamic import profile_figures

        figs = profile_figures(fit, dict(zip(fit.names, fit.units)))
        figs = [Figure("static_curve", f"{uname} [MU]", f"τ{sfx} = τg'·sin angle [N·m]", curves,
                       caption="propeller static characteristic"),
                Figure("residuals", f"{uname} [MU]", "torque residual [N·m]",
                       [Series(U[order], (tau - pred)[order], "residual", "points")],
                       caption="static-curve residuals")] + figs
        for rec in records:
            if "t" in rec.columns:
                psi, _ = angle_from_record(rec, axis, upvals if f"k_{axis}" in upvals else None)
                lv = [i for i in info if i["source"] == rec.label and i["settled"]]
                ser = [Series(rec.signal("t"), psi, "measured angle")]
                for k, i in enumerate(lv):
                    ser.append(Series([i["t_start"], i["t_end"]], [i["angle"]] * 2,
                                      "settled mean" if k == 0 else "", "dashed"))
                figs.append(Figure("staircase", "t [s]", f"{axis} [rad]", ser,
                                   caption=f"staircase record {rec.label}: settled parts used"))
                break
        table = Table("steady levels", [f"{uname} [MU]", "angle [rad]", "samples used",
                                        "samples", "state"],
                      [[round(i["u"], 6), i["angle"], i["n_used"], i["n_total"],
                        "settled" if i["settled"] else i.get("reason", "")] for i in info])
        return ExperimentResult(self.name, params, diags, warnings=warns, notes=notes,
                                figures=figs, tables=[table], upstream_used=used)
