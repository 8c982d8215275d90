"""Quanser elevation dynamics → natural frequency, damping and Je/|L2| per voltage; J_e.

The open-loop logs of ``elevation-static``: after the step the arm lifts and oscillates,
lightly damped, about its rest elevation ē. A damped sinusoid c + A·e^(−σt)·cos(ωd·t + φ) is
fitted to the oscillation (from the first maximum after lift-off), giving ωn² = σ² + ωd² and
ζ = σ/ωn; when the rest elevation creeps (a real rig's motors warm up), a centre drifting
as c + c1·t is fitted with it, kept when AIC prefers it by more than 10. Linearised about ē as the CE150 body dynamics,

    Je·δe'' + Be·δe' + L2·sin(ē − ec)·δe = 0
    ⇒   Je/|L2| = |sin(ē − ec)|/ωn²,   Be/Je = 2ζωn,

with the centre-of-gravity offset ec of the chosen static model when a parameter file gives it
(``e_c`` from ``elevation-static``; 0, the point-mass balance, otherwise),

reported per voltage (a table and a plot across voltages). A log whose damped sinusoid follows
it at under 60 % is flagged and left out of Je/|L2| and J_e; the errors of ωn and ζ are
Newey-West where the sinusoid's residuals are not white, so that they carry its misfit. ē, the
centre of the fitted oscillation, is not elevation-static's settled elevation (the centre of
the settled end): both are in the table. With the geometry, L2 = g·(mc·lc − 2·mp·lh) (m_p the
mass of one motor) turns the ratio into Je per voltage; J_e is their weighted mean, and its
point-mass value is compared.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec
from heli_id.report.figures import Figure, Series, Table
from heli_id.experiments.quanser.elevation_static import settled_points
from heli_id.experiments.quanser.common import geometry
from heli_id.solvers.signals.oscillation import damped_sinusoid_fit, natural_frequency
from heli_id.io.params import Parameter
from heli_id.models import quanser


MIN_FIT = 60.0        # % : a sinusoid that misses more is not a measurement of ωn
REST_NOTE = ("two rest elevations per log: ē is the centre of the damped sinusoid fitted from "
             "the first maximum after lift-off (40 s of a decaying swing, whose centre the "
             "nonlinear balance shifts while it is large); 'settled' is elevation-static's, the "
             "centre of the log's settled end (the equilibrium). The stiffness is linearised "
             "about ē, where the oscillation was measured")


class ElevationDynamics(Experiment):
    name = "elevation-dynamics"
    rig_kind = "quanser"
    summary = "elevation oscillation per voltage, Je/|L2|, J_e"
    listing = 110                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "edyn": ("heli-id fit elevation-dynamics {Q}elev_27.csv {Q}elev_32.csv {Q}elev_37.csv "
                 "{Q}elev_42.csv --params static.toml -o edyn.toml",
                 ("static",)),
    }
    table_columns = ("t", "elev")
    options = (Option("tail", float, 0.4, "fraction at the end of each log taken as settled"),)

    def uses(self, options):
        return ("e_offset", "e_c") + quanser.GEOMETRY_KEYS

    def gives(self, options):
        return (ParamSpec("J_e", "kg*m^2", "elevation inertia (with the geometry)"),
                ParamSpec("B_e", "N*m*s", "elevation damping (with the geometry)"))

    def _fit(self, records, upstream, options, init):
        warns = []
        pts = settled_points(records, upstream, options["tail"], warns)
        if not pts:
            raise InputError(f"{records[0].label}: no log in which the arm lifted off")
        geom = geometry(records[0], upstream, needed_by=self.name, required=False)
        L2 = abs(quanser.constants({**geom, "K_f": 1.0})["L2"]) if geom else None
        # the stiffness of the static model: L2·sin(ē − ec), ec from elevation-static if given
        ec = upstream.value("e_c") if "e_c" in upstream else 0.0
        notes = [f"linearised with the centre-of-gravity offset e_c = {math.degrees(ec):.1f}° "
                 "from the parameter files" if ec else "linearised with the point-mass "
                 "balance (no e_c given; elevation-static identifies it)"]
        res, figs = [], []
        for p in pts:
            out = oscillation(p, ec, L2, warns)
            if out is not None:
                res.append(out[0])
                figs.append(replace(out[1], name=f"oscillation_{len(res)}"))
        if not res:
            raise InputError("elevation-dynamics: no oscillation could be fitted")
        params, diags = {}, {"per_voltage": res}
        notes += [f"Vs = {r['vs']:g} V: ē = {math.degrees(r['e_bar']):.1f}° (settled "
                  f"{math.degrees(r['e_settled']):.1f}°), ωn = {r['omega_n']:.4g} ± "
                  f"{r['omega_n_se']:.2g} rad/s, ζ = {r['zeta']:.3g}, Je/|L2| = {r['ratio']:.4g} "
                  f"± {r['ratio_se']:.2g} s² (damped sinusoid fit {r['fit_percent']:.1f} %"
                  + (", left out" if r["excluded"] else "") + ")" for r in res]
        notes.append(REST_NOTE)
        if any(r["stderr_kind"] != "white residuals" for r in res):
            notes.append("the errors of ωn, ζ and Je/|L2| are Newey-West where a sinusoid's "
                         "residuals are not white (they carry its misfit; omega_n_se_white per "
                         "voltage keeps the white-noise ones)")
        warns += [f"Vs = {r['vs']:g} V: the damped sinusoid follows the oscillation at only "
                  f"{r['fit_percent']:.1f} % (a drifting centre or a changing frequency): "
                  + (f"below {MIN_FIT:g} %, left out of Je/|L2| and J_e" if r["excluded"] else
                     "its ωn and ζ are rough") for r in res if r["fit_percent"] < 70]
        used = [r for r in res if not r["excluded"]]
        if not used:
            raise InputError(f"elevation-dynamics: no damped sinusoid fits its log at "
                             f"{MIN_FIT:g} % or better: no Je/|L2| to give")
        warns += ratio_spread(used)
        if L2:
            params, pm = inertia_parameters(used, geom, self.name)
            diags["J_e_point_mass"] = pm
            Jm = params["J_e"].value
            notes.append(f"J_e = {Jm:.4g} kg·m² from the oscillations against {pm:.4g} from the "
                         f"point-mass geometry ({100 * (Jm / pm - 1):+.0f} %)")
        else:
            notes.append("J_e and B_e need the geometry (l_c, l_h, l_p, m_c, m_p as metadata, "
                         "--set, or the parameter file of hover or elevation-static run with "
                         "it): without it this run gives Je/|L2| and ζ per voltage only")
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, notes=notes,
                                figures=across_voltages(res) + figs, tables=[table(res, L2)])


def oscillation(p, ec: float, L2: float | None, warns):
    """The damped sinusoid of one log from its first maximum after lift-off: (row, figure),
    or None (and a warning) when the log holds no lightly damped oscillation."""
    t, e = p["t"], p["elev"]
    lifted = np.flatnonzero(e > p["rest"] + 0.5 * (p["e"] - p["rest"]))
    if lifted.size == 0:
        return None
    i0 = lifted[0]
    j = i0 + int(np.argmax(e[i0:i0 + int(5 / (t[1] - t[0]))]))
    stop = min(t.size, j + int(40 / (t[1] - t[0])))    # the decay is over by then
    tt, ee = t[j:stop], e[j:stop]
    if tt.size < 50:
        warns.append(f"{p['source']}: too short after lift-off")
        return None
    fit, model = damped_sinusoid_fit(tt, ee)
    drifting, dmodel = damped_sinusoid_fit(tt, ee, drift=True)
    if drifting.success and drifting.aic < fit.aic - 10:    # a creeping rest elevation
        fit, model = drifting, dmodel
    white_se = natural_frequency(fit)[1]
    fit, kind = misfit_errors(fit)
    wn, wn_se, zeta = natural_frequency(fit)
    wd = fit.values[3]
    eb = float(np.mean(fit.values[0] + (fit.values[5] * (tt - tt[0]) if fit.values.size > 5
                                        else 0.0)))      # the mean rest elevation
    if not fit.success or zeta >= 0.9 or wd * (tt[-1] - tt[0]) < 4 * math.pi:
        warns.append(f"{p['source']}: no lightly damped oscillation to fit (ζ = {zeta:.2f}, "
                     f"{wd * (tt[-1] - tt[0]) / (2 * math.pi):.1f} periods): left out")
        return None
    ratio = abs(math.sin(eb - ec)) / wn ** 2
    ratio_se = 2 * ratio * wn_se / wn
    from heli_id.solvers.metrics import fit_percent

    fp = fit_percent(ee, model(fit.values))
    row = {"vs": p["vs"], "e_bar": eb, "e_settled": p["e"], "omega_n": wn, "omega_n_se": wn_se,
           "omega_n_se_white": white_se, "stderr_kind": kind, "zeta": zeta,
           "ratio": ratio, "ratio_se": ratio_se, "fit_percent": fp, "excluded": fp < MIN_FIT,
           "centre_drift_deg_per_s": math.degrees(fit.values[5]) if fit.values.size > 5 else 0.0}
    if L2:
        row.update({"J_e": ratio * L2, "J_e_se": ratio_se * L2,
                    "B_e": 2 * zeta * wn * ratio * L2})
    fig = Figure("oscillation", "t [s]", "elevation [deg]",
                 [Series(t, np.degrees(e), "measured"),
                  Series(tt, np.degrees(model(fit.values)), "damped sinusoid", "dashed")],
                 caption=f"{p['source']}: Vs = {p['vs']:g} V, ωn = {wn:.3g} rad/s, "
                         f"ζ = {zeta:.3g}")
    return row, fig


def misfit_errors(fit):
    """The sinusoid's errors with its misfit in them: Newey-West over the residuals'
    correlation length when they are not white (a model that misses the data leaves slow,
    correlated residuals, and s²·(JᵀJ)⁻¹ would be far too confident)."""
    from heli_id.solvers.residuals import autocorrelation_test
    from heli_id.solvers.uncertainty import coloured_residual_errors

    out, kind = coloured_residual_errors(fit, autocorrelation_test(fit.residuals)["white"])
    return out, "white residuals" if "stderr_white" not in kind else "Newey-West"


def ratio_spread(res) -> list[str]:
    """A warning when Je/|L2| changes across the voltages beyond its errors: one linearised
    pendulum with one inertia does not describe the range."""
    r = np.array([x["ratio"] for x in res])
    se = np.array([x["ratio_se"] for x in res])
    if r.size < 2:
        return []
    w = 1 / np.maximum(se, 1e-300) ** 2
    m = np.sum(w * r) / np.sum(w)
    chi2 = float(np.sum(w * (r - m) ** 2))
    if chi2 / (r.size - 1) < 9 or np.ptp(r) < 0.05 * m:    # within errors, or within 5 %
        return []
    lo, hi = int(np.argmin(r)), int(np.argmax(r))
    return [f"Je/|L2| ranges from {r[lo]:.3g} s² (at {res[lo]['vs']:g} V) to {r[hi]:.3g} s² (at "
            f"{res[hi]['vs']:g} V), beyond its errors: the linearised pendulum's stiffness "
            "L2·sin(ē − ec) does not hold over this range (a thrust-dependent term, a dead band "
            "or the cg offset); J_e from it is an average"]


def inertia_parameters(res, geom, experiment: str):
    """J_e: the weighted mean over the voltages, its standard error the larger of the fits'
    and the spread across voltages (the honest one when they disagree); B_e the mean."""
    J = np.array([r["J_e"] for r in res])
    w = 1 / np.array([r["J_e_se"] for r in res]) ** 2
    Jm = float(np.sum(w * J) / np.sum(w))
    se = max(float(math.sqrt(1 / np.sum(w))),
             float(J.std(ddof=1) / math.sqrt(J.size)) if J.size > 1 else 0.0)
    B = np.array([r["B_e"] for r in res])
    params = {"J_e": Parameter(Jm, "kg*m^2", se, experiment),
              "B_e": Parameter(float(B.mean()), "N*m*s",
                               float(B.std(ddof=1) / math.sqrt(B.size)) if B.size > 1 else None,
                               experiment)}
    return params, quanser.point_mass_inertias(geom)["J_e"]


def across_voltages(res) -> list[Figure]:
    vs = np.array([r["vs"] for r in res])
    used = [r for r in res if not r["excluded"]]
    return [Figure("ratio_vs_voltage", "Vs [V]", "Je/|L2| [s²]",
                   [Series([r["vs"] for r in used], [r["ratio"] for r in used], "per voltage",
                           "errorbar", yerr=[r["ratio_se"] for r in used])],
                   caption=f"Je/|L2| across voltages (sinusoid fits below {MIN_FIT:g} % left "
                           "out)"),
            Figure("damping_vs_voltage", "Vs [V]", "ζ [1]",
                   [Series(vs, [r["zeta"] for r in res], "damping ratio", "points")],
                   caption="damping ratio across voltages")]


def table(res, L2) -> Table:
    return Table("per voltage (ē: centre of the fitted oscillation; settled: elevation-static's)",
                 ["Vs [V]", "ē [deg]", "settled [deg]", "ωn [rad/s]", "ζ", "Je/|L2| [s²]"]
                 + (["Je [kg·m²]"] if L2 else []) + ["sinusoid fit [%]", "used"],
                 [[r["vs"], math.degrees(r["e_bar"]), math.degrees(r["e_settled"]), r["omega_n"],
                   r["zeta"], r["ratio"]] + ([r["J_e"]] if L2 else [])
                  + [r["fit_percent"], "no (fit below %g %%)" % MIN_FIT if r["excluded"] else "yes"]
                  for r in res])
