"""Quanser elevation static characteristic → V_s0 (and e_c, V_dz for the richer models), K_f.

Several open-loop logs, each with both motors at one constant voltage, each settling to a rest
elevation: the settled elevation against Vs = Vf + Vb is the static characteristic. Fitted
(residuals in elevation, where the encoder measures) and compared by AIC:

- ``point-mass``:           Vs = Vs0·cos e
- ``cg-offset``:            Vs = Vs0·cos(e − ec)
- ``dead-band``:            Vs − 2·Vdz = Vs0·cos e
- ``cg-offset+dead-band``:  Vs − 2·Vdz = Vs0·cos(e − ec)

(e below the balance, e = ec − acos((Vs − 2·Vdz)/Vs0)), within physical ranges (|ec| ≤ 90°,
0 ≤ Vdz < the lowest voltage that lifted the arm); a model whose fit runs to such a limit is not
a candidate, and that is said. Starting values come from the linear
least squares of Vs on [1, cos e, sin e], which is the last model rearranged. The settled
elevation of a log is the mean of its last ``--tail`` fraction (the oscillation is lightly
damped; its amplitude there is reported), or better the centre of a damped sinusoid fitted
to that settled part when the fit holds (a large swing's centre is shifted by the nonlinear
balance: a log still swinging by more than 3° is flagged); a log whose arm never lifted off its resting elevation
(the first half second) is left out with a warning. ``diagnostics.rmse_deg`` is the RMS of the
chosen model's residual in degrees; the point-mass model's miss is stated. With the geometry,
Kf follows from the chosen Vs0 (Vs0 = −L2/L3): the geometry is l_c, l_h, l_p [m], m_c [kg] (the
counterweight) and m_p [kg], the mass of ONE motor with its propeller (the arm carries two:
L2 = g·(m_c·l_c − 2·m_p·l_h)); a K_f of the wrong sign (a counterweight that outweighs the
motors) is warned about.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics, params_from_fit, propagate_upstream)
from heli_id.report.document import rounded
from heli_id.report.figures import Figure, Series, Table
from heli_id.solvers.uncertainty import block_mean_se
from heli_id.solvers.signals.oscillation import damped_sinusoid_fit
from heli_id.experiments.quanser.common import (elevation, geometry,
                                                geometry_parameters, voltages)
from heli_id.solvers import nonlinear_lsq
from heli_id.io.params import Parameter
from heli_id.models import quanser

MODELS = {"point-mass": ("V_s0",), "cg-offset": ("V_s0", "e_c"),
          "dead-band": ("V_s0", "V_dz"), "cg-offset+dead-band": ("V_s0", "e_c", "V_dz")}
UNIT = {"V_s0": "V", "e_c": "rad", "V_dz": "V"}


def acos_c(x):
    """arccos that passes complex-step perturbations; real parts clipped to [−1, 1]."""
    xr = np.real(x)
    return np.arccos(np.where(np.abs(xr) > 1, np.sign(xr) * (1 - 1e-12) + 0 * x, x))


def predict(model, th, vs):
    p = dict(zip(MODELS[model], th))
    arg = (vs - 2 * p.get("V_dz", 0.0)) / p["V_s0"]
    return p.get("e_c", 0.0) - acos_c(arg)


def settled_points(records, upstream, tail, warns):
    pts = []
    for rec in records:
        t = rec.signal("t")
        e = elevation(rec, upstream)
        vf, vb = voltages(rec)
        k = int((1 - tail) * rec.n)
        rest = float(np.median(e[t <= t[0] + 0.5]))
        es = e[k:]
        vs = float(np.median((vf + vb)[k:]))
        amp = float((np.percentile(es, 98) - np.percentile(es, 2)) / 2)
        if np.max(np.abs(e)) > math.pi / 2:
            warns.append(f"{rec.label}: at Vs = {vs:g} V the arm swung past the vertical (no "
                         "settled elevation): left out")
            continue
        if np.mean(es) < rest + math.radians(2.0):
            warns.append(f"{rec.label}: at Vs = {vs:g} V the arm did not lift off its resting "
                         f"elevation ({math.degrees(rest):.1f}°): left out")
            continue
        level, level_se, how = float(np.mean(es)), block_mean_se(es), "tail mean"
        # a lightly damped swing is still going at the end of the log: its equilibrium is the
        # centre of a damped sinusoid fitted to the settled part, where the swing is smallest
        # (a large swing's centre is shifted by the nonlinear balance)
        lifted = np.flatnonzero(e > rest + 0.5 * (level - rest))
        if lifted.size:
            seg = slice(k, None)
            try:
                fit, _ = damped_sinusoid_fit(t[seg], e[seg])
                if fit.success and abs(fit.values[0] - level) < 3 * amp + math.radians(1):
                    level, level_se, how = float(fit.values[0]), float(fit.stderr[0]), \
                        "damped-sinusoid centre"
            except Exception:
                pass
        if amp > math.radians(3.0):
            warns.append(f"{rec.label}: still swinging ±{math.degrees(amp):.1f}° at the end: the "
                         "centre of a large swing is shifted by the nonlinear balance (log longer)")
        pts.append({"source": rec.label, "vs": vs, "e": level, "e_se": level_se, "how": how,
                    "amplitude": amp, "rest": rest, "t": t, "elev": e, "k": k})
    return pts


class ElevationStatic(Experiment):
    name = "elevation-static"
    rig_kind = "quanser"
    summary = "static elevation vs voltage, models by AIC"
    no_start = "its start is the exact least squares of the rearranged balance"
    listing = 100                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "static": ("heli-id fit elevation-static {Q}elev_27.csv {Q}elev_32.csv {Q}elev_37.csv "
                   "{Q}elev_42.csv --params offset.toml -o static.toml",
                   ("offset",)),
    }
    table_columns = ("t", "elev")
    options = (Option("tail", float, 0.4, "fraction at the end of each log taken as settled"),)

    def uses(self, options):
        return ("e_offset",) + quanser.GEOMETRY_KEYS

    def gives(self, options):
        return (ParamSpec("V_s0", "V", "hover voltage of the balance"),
                ParamSpec("K_f", "N/V", "motor force constant (with the geometry)"),
                ParamSpec("e_c", "rad", "centre-of-gravity offset angle"),
                ParamSpec("V_dz", "V", "thrust dead band per motor"))

    def _fit(self, records, upstream, options, init):
        warns, notes = [], []
        pts = settled_points(records, upstream, options["tail"], warns)
        if len(pts) < 2:
            raise InputError(f"{records[0].label}: {len(pts)} usable log(s): the static "
                             "characteristic needs several voltages at which the arm lifts")
        vs = np.array([p["vs"] for p in pts])
        e = np.array([p["e"] for p in pts])
        if np.unique(vs).size < 2:
            raise InputError("elevation-static: every log has the same voltage")
        fits = fit_models(vs, e, warns)
        best = min(fits, key=lambda m: fits[m].aic)
        f = fits[best]
        rmse = {m: math.degrees(fi.rmse) for m, fi in fits.items()}
        extra = offset_covariance(vs, e, best, f, upstream)
        params = params_from_fit(f, self.name, extra)
        geom = geometry(records[0], upstream, needed_by=self.name, required=False)
        if geom is not None:
            vs0, se = params["V_s0"].value, params["V_s0"].stderr
            kf = quanser.kf_from_hover(vs0, geom, geom["g"])
            params["K_f"] = Parameter(kf, "N/V", abs(kf) * se / vs0, self.name)
            params.update(geometry_parameters(geom, self.name))
            warns.extend(kf_sign_warnings(kf, geom, vs0))
        diags = {**fit_diagnostics(f, extra), "model": best, "rmse_deg": rmse[best],
                 "rmse_deg_by_model": rmse, "aic_by_model": {m: fi.aic for m, fi in fits.items()},
                 "n_logs": len(pts)}
        notes.append(f"{best} chosen by AIC; RMS residual {rmse[best]:.2f}°")
        notes.append("each log's rest elevation is its settled one: the centre of its last "
                     f"{100 * options['tail']:.0f} % (damped-sinusoid centre, else the mean; "
                     "elevation-dynamics' ē is the centre of the whole decaying swing, shifted "
                     "while the swing is large)")
        if "point-mass" in rmse and best != "point-mass":
            notes.append(f"the point-mass balance Vs = Vs0·cos e misses by {rmse['point-mass']:.2f}° "
                         f"RMS (against {rmse[best]:.2f}° for {best})")
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, notes=notes,
                                figures=figures(vs, e, fits, best),
                                tables=tables(pts, fits, rmse))


def kf_sign_warnings(kf: float, geom, vs0: float) -> list[str]:
    """A thrust constant of the wrong sign is said: the geometry then has the counterweight
    outweigh the motors, so the arm would rise unpowered, against the logs."""
    if kf > 0:
        return []
    back, front = geom["m_c"] * geom["l_c"], 2 * geom["m_p"] * geom["l_h"]
    return [f"K_f = {kf:.4g} N/V has the wrong sign: with this geometry the counterweight side "
            f"outweighs the motors (m_c·l_c = {back:.4g} kg·m ≥ 2·m_p·l_h = {front:.4g} kg·m), "
            f"so the arm would rise unpowered, yet the logs need Vs0 = {vs0:.3g} V to hold it "
            "level: the geometry does not describe the rig (m_p is the mass of ONE motor with "
            "its propeller; check m_c, l_c and m_p)"]


def offset_covariance(vs, e, model: str, f, upstream):
    """What the encoder offset's standard error adds to the balance's parameters (delta
    method): every settled elevation moves with e_offset, so V_s0, e_c and V_dz do too; None
    without an offset that has a standard error."""
    off = upstream.get("e_offset") if "e_offset" in upstream else None
    if off is None or not off.stderr:
        return None
    names = MODELS[model]
    _, lim = starts_and_limits(vs, e)
    bounds = ([lim[n][0] for n in names], [lim[n][1] for n in names])

    def core(vals):
        shifted = e + (vals["e_offset"] - off.value)
        return nonlinear_lsq(lambda th: shifted - predict(model, th, vs), list(f.values),
                             list(names), [UNIT[n] for n in names], bounds=bounds).values
    return propagate_upstream(core, {"e_offset": off})


def starts_and_limits(vs, e):
    """Starting values from the linear least squares of Vs on [1, cos e, sin e] (the richest
    model rearranged: Vs = 2Vdz + Vs0·cos ec·cos e + Vs0·sin ec·sin e), and the physical
    ranges: a centre of gravity anywhere from straight above to straight below the pivot
    (|ec| ≤ 90°), a dead band below the lowest voltage that lifted the arm, a positive hover
    voltage."""
    X = np.column_stack([np.ones_like(e), np.cos(e), np.sin(e)])
    c = np.linalg.lstsq(X, vs, rcond=None)[0] if vs.size >= 3 else np.array([0, vs.mean(), 0])
    vs0_l = float(math.hypot(c[1], c[2])) or float(vs.max())
    ec_l = float(math.atan2(c[2], c[1]))
    dz_l = float(c[0] / 2)
    starts = {"point-mass": [max(vs.max() / np.cos(e[np.argmax(vs)]), vs.max()) * 1.001],
              "cg-offset": [vs0_l, ec_l], "dead-band": [vs0_l, max(dz_l, 0.0)],
              "cg-offset+dead-band": [vs0_l, ec_l, dz_l]}
    lim = {"V_s0": (1e-6, np.inf), "e_c": (-math.pi / 2, math.pi / 2),
           "V_dz": (0.0, 0.5 * float(vs.min()) * 0.999)}
    return starts, lim


def fit_models(vs, e, warns) -> dict:
    """Every model that has fewer parameters than points, fitted within its physical ranges;
    one that runs to a limit is not a candidate (and that is said)."""
    starts, lim = starts_and_limits(vs, e)
    fits = {}
    for m, names in MODELS.items():
        if len(names) >= vs.size:
            warns.append(f"{m}: {len(names)} parameters for {vs.size} points: not fitted")
            continue
        lo = [lim[n][0] for n in names]
        hi = [lim[n][1] for n in names]
        x0 = [min(max(v, a + 1e-6 * (1 + abs(a))), b - 1e-6 * (1 + abs(b)) if np.isfinite(b) else v)
              for v, a, b in zip(starts[m], lo, hi)]
        f = nonlinear_lsq(lambda th, m=m: e - predict(m, th, vs), x0, list(names),
                          [UNIT[n] for n in names], bounds=(lo, hi))
        if not (f.success and np.all(np.isfinite(f.values))):
            continue
        if f.at_bound:
            warns.append(f"{m}: {', '.join(f.at_bound)} at its physical limit: not a candidate")
            continue
        fits[m] = f
    if not fits:
        raise FitError("elevation-static: no model could be fitted")
    return fits


def figures(vs, e, fits, best) -> list[Figure]:
    vv = np.linspace(vs.min() * 0.95, vs.max() * 1.02, 200)
    ser = [Series(vs, np.degrees(e), "settled elevation", "points")]
    for m, fi in fits.items():
        ser.append(Series(vv, np.degrees(np.real(predict(m, fi.values, vv))), m,
                          "line" if m == best else "dashed"))
    return [Figure("static", "Vs = Vf + Vb [V]", "settled elevation [deg]", ser,
                   caption="static characteristic: data and every model"),
            Figure("residuals", "Vs [V]", "residual [deg]",
                   [Series(vs, np.degrees(e - np.real(predict(m, fi.values, vs))), m, "points")
                    for m, fi in fits.items()], caption="residuals")]


def tables(pts, fits, rmse) -> list[Table]:
    return [Table("logs", ["log", "Vs [V]", "elevation [deg]", "stderr [deg]",
                           "oscillation amplitude [deg]"],
                  [[p["source"], p["vs"], math.degrees(p["e"]), math.degrees(p["e_se"]),
                    math.degrees(p["amplitude"])] for p in pts]),
            Table("models", ["model", "AIC", "RMSE [deg]", "parameters"],
                  [[m, fi.aic, rmse[m], ", ".join(f"{n} = {rounded(v, s)}" for n, v, s in
                                                   zip(fi.names, fi.values, fi.stderr))]
                   for m, fi in fits.items()])]
