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
from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics, params_from_fit, propagate_upstream)
from heli_id.experiments.ce150.common import (OTHER_MOTOR, angle_from_record, extra_mass_torque,
                                              require_axis)
from heli_id.solvers import find_steady_levels, linear_lsq, nonlinear_lsq
from heli_id.solvers.identifiability import analyse
from heli_id.solvers.metrics import fit_percent
from heli_id.report.figures import Figure, Series, Table, cost_figures


class Setup(NamedTuple):
    input: str         # command column
    axis: str          # the angle that balances gravity
    gravity: str       # gravity-torque key
    suffix: str        # parameter suffix


SETUPS = {"main": Setup("u1", "elev", "tau_g", "1"), "side": Setup("u2", "azim", "tau_gext", "2")}
POSITIVE = ([1e-12, 1e-12], [np.inf, np.inf])


class Points(NamedTuple):
    u: np.ndarray          # command of each steady level [MU]
    angle: np.ndarray      # its steady angle [rad]
    tau_g: np.ndarray      # effective gravity torque τg' there [N·m]
    levels: list[dict]     # every level found, settled or not, for the report


def tau_physical(u, kappa, s):
    """τ(u) = sign(u)·(κ/2)·(s + 2|u| − √(s² + 4·s·|u|)) [N·m]."""
    au = np.abs(np.real(u)) if np.iscomplexobj(u) else np.abs(u)
    sg = np.sign(np.real(u)) if np.iscomplexobj(u) else np.sign(u)
    return sg * 0.5 * kappa * (s + 2 * au - np.sqrt(s * s + 4 * s * au))


def tau_abc(u, a, b, c):
    """The physical model in its original, non-identifiable parameters (a, b, c)."""
    au, sg = np.abs(u), np.sign(u)
    return sg * c / (2 * a * a) * (b * b + 2 * a * au - b * np.sqrt(b * b + 4 * a * au))


def steady_points(records, setup: Setup, upvals, min_samples: int) -> Points:
    """The steady levels of every record: table rows, or the settled parts of a staircase."""
    U, PSI, TG, info = [], [], [], []
    calib = upvals if f"k_{setup.axis}" in upvals else None
    for rec in records:
        psi, _ = angle_from_record(rec, setup.axis, calib)
        u = rec.signal(setup.input)
        tg = upvals[setup.gravity] + extra_mass_torque(
            rec, setup.axis, lever_hint="position of the extra mass on the centre-of-gravity "
            "line, m")
        if "t" not in rec.columns:
            U.extend(u); PSI.extend(psi); TG.extend(tg)
            info.extend({"source": f"{rec.label} {rec.line_of(i)}", "u": float(u[i]),
                         "angle": float(psi[i]), "n_used": 1, "n_total": 1, "settled": True}
                        for i in range(rec.n))
            continue
        t = rec.signal("t")
        for lev in find_steady_levels(t, u, psi, min_samples=min_samples):
            i = min(int(np.searchsorted(t, lev.t_end)), rec.n - 1)
            info.append({"source": rec.label, "u": lev.u, "angle": lev.y, "angle_se": lev.y_se,
                         "n_used": lev.n_used, "n_total": lev.n_total, "t_start": lev.t_start,
                         "t_end": lev.t_end, "settled": lev.settled, "reason": lev.reason})
            if lev.settled:
                U.append(lev.u); PSI.append(lev.y); TG.append(tg[i])
    return Points(np.array(U), np.array(PSI), np.array(TG), info)


def _scan_start(U, tau, sw) -> list[float]:
    """Variable projection: for fixed s the torque is linear in kappa; scan s."""
    best = (np.inf, 1.0, 1.0)
    for s in np.logspace(-4, 2, 121) * float(np.max(np.abs(U))):
        f = tau_physical(U, 1.0, s)
        den = (sw * f) @ (sw * f)
        if den <= 0:
            continue
        kappa = ((sw * f) @ (sw * tau)) / den
        r = sw * (tau - kappa * f)
        if r @ r < best[0] and kappa > 0:
            best = (r @ r, kappa, s)
    return [best[1], best[2]]


def estimate(pts: Points, model: str, names, init=None):
    """(fit, torque τ = τg'·sin ψ, weights, residual function of the physical model)."""
    tau = pts.tau_g * np.sin(pts.angle)
    # the encoder angle is measured: τ carries noise τg'·cos ψ·δψ
    w = 1.0 / np.maximum((pts.tau_g * np.cos(pts.angle)) ** 2, 1e-12)
    U = pts.u
    if model == "empirical":
        X = np.column_stack([U * np.abs(U), U])
        return linear_lsq(X, tau, names, ["N*m/MU^2", "N*m/MU"], weights=w,
                          method="weighted linear least squares"), tau, w, None
    sw = np.sqrt(w)
    init = init or {}
    x0 = _scan_start(U, tau, sw) if not all(n in init for n in names) else [0.0, 0.0]
    x0 = [init.get(names[0], x0[0]), init.get(names[1], x0[1])]

    def resid(th):
        return sw * (tau - tau_physical(U, th[0], th[1]))
    fit = nonlinear_lsq(resid, x0, names, ["N*m/MU", "MU"], bounds=POSITIVE)
    return fit, tau, w, resid


def predict(model: str, values, u):
    if model == "empirical":
        return values[0] * u * np.abs(u) + values[1] * u
    return tau_physical(u, *values)


def symmetry(U, kappa, s):
    """The null direction of the physical model's Jacobian in (a, b, c), found numerically:
    (identifiability, relative smallest singular value, alignment with (k·a, √k·b, k·c))."""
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
    return ident, float(sv[-1] / sv[0]), float(abs(v @ family) / np.linalg.norm(family))


def check_points(pts: Points, label: str, uname: str, model: str) -> list[str]:
    """Refuse what cannot be fitted; warnings for what can, with care."""
    warns = [f"level u = {i['u']:.4g} MU in {i['source']} {i['reason']}: not used"
             for i in pts.levels if not i["settled"]]
    U = pts.u
    if U.size < 3:
        raise InputError(f"{label}: {U.size} usable steady level(s), too few "
                         "for a two-parameter curve with standard errors (needs 3)")
    if np.unique(np.round(np.abs(U), 9)).size < 2:
        raise InputError(f"{label}: all levels at the same |{uname}|: the curve "
                         "is not identifiable; step the input over its range")
    if np.any(np.abs(U) > 1 + 1e-9):
        warns.append(f"{uname} exceeds the ±1 MU saturation of the rig")
    if np.any(np.abs(pts.angle) >= math.pi / 2):
        raise InputError(f"{label}: a steady angle reaches the vertical: add "
                         "extra mass (delta_m, l0) so every level settles below it")
    if model == "physical" and np.any(U < 0) and np.any(U > 0):
        warns.append("physical model fitted with its odd extension to negative inputs")
    return warns


def check_fit(fit, model: str) -> None:
    if not fit.success:
        raise FitError(f"motor-static: the {model} fit did not converge ({fit.message}); "
                       "try --init or the empirical model")
    if fit.at_bound:
        raise FitError(f"motor-static: {', '.join(fit.at_bound)} ran to its bound 0: the "
                       f"data do not support the {model} model (try --model empirical)")
    if not fit.identifiability.identifiable:
        raise FitError("motor-static: " + "; ".join(fit.identifiability.warnings))


class MotorStatic(Experiment):
    name = "motor-static"
    rig_kind = "ce150"
    summary = "propeller static curve a1, b1 (or kappa1, s1; --motor side)"
    uses_init = True
    listing = 30                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "motor": ("heli-id fit motor-static {C}motor_static.csv --params grav.toml -o motor.toml "
                  "--report motor.pdf",
                  ("grav",)),
        "motor_phys": ("heli-id fit motor-static {C}motor_static.csv --model physical --params "
                       "grav.toml -o motor_physical.toml",
                       ("grav",)),
        "motor_side": ("heli-id fit motor-static {C}motor_static_side.csv --motor side --params "
                       "grav_azim.toml -o motor_side.toml",
                       ("grav_azim",)),
    }
    table_columns = ("u1",)
    options = (
        Option("motor", str, "main", "main motor (u1, elevation) or side motor (u2, "
               "inclined azimuth)", choices=("main", "side")),
        Option("model", str, "empirical", "empirical a*u|u| + b*u, or the physical model "
               "(identifiable kappa, s)", choices=("empirical", "physical")),
        Option("min_samples", int, 20, "fewest settled samples a staircase level must have",
               least=(2, "a level's mean needs 2 settled samples for its standard error")),
    )

    def check_record(self, record, options):
        motor = options["motor"]
        require_axis(record, SETUPS[motor].axis, OTHER_MOTOR[motor])

    def needs(self, options):
        return (SETUPS[options["motor"]].gravity,)

    def uses(self, options):
        ax = SETUPS[options["motor"]].axis
        return (f"k_{ax}", f"y_{ax}0")

    def gives(self, options):
        sfx = SETUPS[options["motor"]].suffix
        if options["model"] == "physical":
            return (ParamSpec(f"kappa{sfx}", "N*m/MU", "kappa = c/a of the physical model"),
                    ParamSpec(f"s{sfx}", "MU", "s = b^2/a of the physical model"))
        return (ParamSpec(f"a{sfx}", "N*m/MU^2", "quadratic coefficient of tau(u)"),
                ParamSpec(f"b{sfx}", "N*m/MU", "linear coefficient of tau(u)"))

    def _fit(self, records, upstream, options, init):
        setup, model = SETUPS[options["motor"]], options["model"]
        names = [p.key for p in self.gives(options)]
        keys = [setup.gravity] + [k for k in self.uses(options) if k in upstream]
        upvals = {k: upstream.value(k) for k in keys}
        pts = steady_points(records, setup, upvals, options["min_samples"])
        warns = check_points(pts, records[0].label, setup.input, model)
        fit, tau, w, resid = estimate(pts, model, names, init)
        check_fit(fit, model)
        used = {k: upstream.get(k) for k in keys}

        def core(vals):
            again = steady_points(records, setup, vals, options["min_samples"])
            return estimate(again, model, names, dict(zip(names, fit.values)))[0].values

        extra = propagate_upstream(core, used)
        diags = {**fit_diagnostics(fit, extra),
                 "fit_percent": fit_percent(tau, predict(model, fit.values, pts.u)),
                 "levels": [{k: v for k, v in i.items() if k != "reason" or v} for i in pts.levels],
                 "n_levels": int(pts.u.size)}
        other = "physical" if model == "empirical" else "empirical"
        ofit, notes = self._compare(pts, options, model, other, fit, diags, warns)
        phys = fit if model == "physical" else ofit
        if phys is not None and np.all(np.isfinite(phys.values)):
            notes += symmetry_notes(pts.u, phys.values, setup.suffix, diags)
        deferred = [] if resid is None else [
            lambda: cost_figures(_profile(resid, fit), dict(zip(fit.names, fit.units)))]
        return ExperimentResult(experiment=self.name,
                                parameters=params_from_fit(fit, self.name, extra),
                                diagnostics=diags,
                                warnings=warns, notes=notes,
                                figures=figures(records, pts, tau, model, fit, ofit, setup, upvals),
                                tables=[level_table(pts, setup.input)], upstream_used=used,
                                deferred=deferred)

    def _compare(self, pts, options, model, other, fit, diags, warns):
        """The other model on the same weighted data, compared by AIC (informative only)."""
        other_names = [p.key for p in self.gives({**options, "model": other})]
        try:
            ofit = estimate(pts, other, other_names)[0]
        except Exception as e:  # the comparison is informative only
            diags["aic"] = {model: fit.aic}
            warns.append(f"the {other} model could not be fitted for comparison ({e})")
            return None, []
        diags["aic"] = {model: fit.aic, other: ofit.aic}
        better = model if fit.aic <= ofit.aic else other
        return ofit, [f"AIC: {model} {fit.aic:.2f}, {other} {ofit.aic:.2f}; {better} is preferred"]


def _profile(resid, fit):
    from heli_id.solvers.profiles import profile

    return profile(resid, fit, bounds=POSITIVE)


def symmetry_notes(U, values, sfx: str, diags) -> list[str]:
    ident, rel_sv, align = symmetry(U, values[0], values[1])
    diags["physical_abc"] = {"relative_smallest_singular_value": rel_sv,
                             "null_direction_alignment": align,
                             "identifiable": ident.identifiable}
    if not ident.identifiable and align > 0.99:
        return [f"physical model: a, b, c are only determined up to (k·a, √k·b, "
                f"k·c) for any k > 0 (the Jacobian in (a, b, c) has a null "
                f"direction, relative singular value {rel_sv:.1e}); only "
                f"kappa{sfx} = c/a and s{sfx} = b²/a are identifiable"]
    return []


def figures(records, pts, tau, model, fit, ofit, setup, upvals) -> list[Figure]:
    U, sfx = pts.u, setup.suffix
    order = np.argsort(U)
    uu = np.linspace(U.min(), U.max(), 200)
    label = {"empirical": "empirical a·u|u| + b·u", "physical": "physical (κ, s)"}
    curves = [Series(U, tau, "steady levels", "points"),
              Series(uu, predict(model, fit.values, uu), label[model])]
    if ofit is not None:
        other = "physical" if model == "empirical" else "empirical"
        curves.append(Series(uu, predict(other, ofit.values, uu),
                             label[other] if other == "physical" else "empirical", "dashed"))
    pred = predict(model, fit.values, U)
    figs = [Figure("static_curve", f"{setup.input} [MU]", f"τ{sfx} = τg'·sin angle [N·m]", curves,
                   caption="propeller static characteristic"),
            Figure("residuals", f"{setup.input} [MU]", "torque residual [N·m]",
                   [Series(U[order], (tau - pred)[order], "residual", "points")],
                   caption="static-curve residuals")]
    rec = next((r for r in records if "t" in r.columns), None)
    if rec is not None:
        psi, _ = angle_from_record(rec, setup.axis,
                                   upvals if f"k_{setup.axis}" in upvals else None)
        lv = [i for i in pts.levels if i["source"] == rec.label and i["settled"]]
        ser = [Series(rec.signal("t"), psi, "measured angle")]
        ser += [Series([i["t_start"], i["t_end"]], [i["angle"]] * 2,
                       "settled mean" if k == 0 else "", "dashed") for k, i in enumerate(lv)]
        figs.append(Figure("staircase", "t [s]", f"{setup.axis} [rad]", ser,
                           caption=f"staircase record {rec.label}: settled parts used"))
    return figs


def level_table(pts: Points, uname: str) -> Table:
    return Table("steady levels", [f"{uname} [MU]", "angle [rad]", "samples used", "samples",
                                   "state"],
                 [[round(i["u"], 6), i["angle"], i["n_used"], i["n_total"],
                   "settled" if i["settled"] else i.get("reason", "")] for i in pts.levels])
