"""Quanser flight dynamics → K1, K2, K3 fitted to logged flight (closed loop is fine).

The linearised model about hover, p'' = K1·Ṽd, e'' = K2·(Vs − V_hover), λ'' = K3·p, is fitted
directly to encoders and voltages rather than computed from the point-mass geometry (both lab
reports found those values inaccurate): p'', e'', λ'' come from a Savitzky-Golay
second-derivative filter D (window ``--window`` s, cubic), and the same D is applied to the
double integral of each regressor (D(∬u) is u smoothed exactly as D(x) smooths x''), so that
the filtering does not bias the gains. By default the regressors are the model's own terms
(``--regressors nonlinear``: e'' on Vs·cos p and cos e, λ'' on Vs·cos e·sin p, K3 then taken
at hover), which removes the bias of the small-angle form on flights that swing the arm.
Each equation is a least-squares regression (e'' on [Vs, 1], which also gives the hover
voltage V_hover = −intercept/K2 as applied, dead band included), with the rate as a further
regressor (``--damping``, default on: the viscous damping that the controller correlates with
the inputs would otherwise bias the gains). Only samples within ``--max-angle`` of the
linearisation point (|p|, |e|) are used. The derivatives' smoothing correlates the
residuals, so the standard errors are Newey-West (lag one window). A logging transient of
hundreds of volts at the start is refused with the advice to trim it (``--t-start``).
When the geometry and K_f are known (``hover`` or ``elevation-static``), the point-mass K1,
K2, K3 are compared.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec
from heli_id.report.figures import Figure, Series, Table
from heli_id.experiments.quanser.common import elevation, geometry, voltages
from heli_id.solvers import linear_lsq
from heli_id.solvers.uncertainty import hac_covariance
from heli_id.io.params import Parameter
from heli_id.models import quanser


LABELS = {"K1": ("Ṽd [V]", "p'' [rad/s²]"), "K2": ("Vs [V]", "e'' [rad/s²]"),
          "K3": ("pitch [rad]", "λ'' [rad/s²]")}
# the physics' signs: thrust pitches the front up (K1 > 0) and lifts the arm (K2 > 0); a
# positive pitch turns the travel negative (K3 < 0)
SIGNS = {"K1": (1, "a positive Vd raises the front motor"),
         "K2": (1, "thrust lifts the arm"), "K3": (-1, "a positive pitch turns the travel "
                                                      "negative")}


def sign_warnings(params, diags, damping: bool) -> list[str]:
    """The gains against the physics' signs, and dampings that would feed energy in."""
    warns = []
    for k, (sign, why) in SIGNS.items():
        p = params[k]
        if p.value * sign <= 0:
            warns.append(f"{k} = {p.value:.3g} ± {p.stderr:.2g} has the wrong sign ({why}): "
                         f"the log does not determine it (R² = {diags[f'{k}_r2']:.3f}), or its "
                         "columns are not the rig's v_f, v_b, elev, pitch, travel in the "
                         "Quanser convention")
        rate = diags.get(f"{k}_rate_coefficient")
        if damping and rate is not None and rate > 0:
            warns.append(f"{k}: the rate coefficient is positive ({rate:.3g} 1/s), a negative "
                         "damping no rig has: the model misses something on this axis (in closed "
                         f"loop typically the motors' lag behind the voltage), which may bias {k}")
    return warns


def log_regressors(rec, upstream, options):
    """The filtered regressors of one log: {axis: (regressor, D(x), D(∫x))}, the constant
    column of the elevation equation, the filter window, and the log's figure.

    The same second-derivative filter D on both sides of x'' = K·u + …: D(x) against D(∬u)
    (and D(∫x) for the damping term), so that the smoothing cancels exactly."""
    from scipy.integrate import cumulative_trapezoid
    from scipy.signal import savgol_filter

    t = rec.uniform_time(200)
    dt = float(t[1] - t[0])
    vf, vb = voltages(rec)
    big = np.flatnonzero(np.abs(vf) + np.abs(vb) > 60)
    if big.size:
        i = int(big[0])
        col, v = max((("v_f", vf[i]), ("v_b", vb[i])), key=lambda cv: abs(cv[1]))
        raise InputError(f"{rec.label}: column '{col}', {rec.line_of(i)}: {v:.0f} V, a logging "
                         f"transient: trim it with --t-start "
                         f"{math.ceil((t[big[-1]] + dt + 0.02) / 0.05) * 0.05:.3g}")
    p, e, lam = rec.signal("pitch"), elevation(rec, upstream), rec.signal("travel")
    win = max(7, int(round(options["window"] / dt)) | 1)

    def D(z):
        return savgol_filter(z, win, 3, deriv=2, delta=dt)

    def I1(z):
        return cumulative_trapezoid(z, dx=dt, initial=0.0)
    keep = np.zeros(t.size, bool)
    keep[win:-win] = True
    keep &= (np.abs(savgol_filter(p, win, 3)) < options["max_angle"]) & \
        (np.abs(e) < options["max_angle"])
    vs = vf + vb
    if options["regressors"] == "nonlinear":
        # the model's own terms: Je·e'' = L2·cos e + L3·Vs·cos p, Jλ·λ'' = L4·Vs·cos e·sin p
        reg = {"p": vf - vb, "e": vs * np.cos(p), "l": vs * np.cos(e) * np.sin(p)}
        const = D(I1(I1(np.cos(e))))
    else:
        reg = {"p": vf - vb, "e": vs, "l": p}
        const = np.ones(t.size)
    rows = {k: (D(I1(I1(reg[k])))[keep], D(x)[keep], D(I1(x))[keep])
            for k, x in (("p", p), ("e", e), ("l", lam))}
    fig = Figure("flight", "t [s]", "angle [rad]", [Series(t, p, "pitch"), Series(t, e, "elevation"),
                                                   Series(t, lam, "travel")],
                 caption=f"flight log {rec.label}")
    return rows, const[keep], win, fig


def regress(name, x, y, rate, const, options, lag):
    """One equation by least squares, Newey-West covariance: (fit, covariance, R², names)."""
    cols, names = [x], [name]
    if const is not None:
        cols.append(const); names.append("c")
    if options["damping"]:
        cols.append(rate); names.append("d")
    X = np.column_stack(cols)
    f = linear_lsq(X, y, names, [""] * len(names))
    r = y - X @ f.values
    return f, hac_covariance(X, r, lag), float(1 - (r @ r) / np.sum((y - y.mean()) ** 2)), X


def hover_voltage(f2, C2):
    """V_hover = −c/K2 of the elevation regression e'' = K2·Vs + c (Vs as applied: the dead
    band is in the intercept), with its standard error."""
    K2, c = f2.values[:2]
    g = np.array([c / K2 ** 2, -1 / K2])
    return float(-c / K2), float(math.sqrt(g @ C2[:2, :2] @ g))


class FlightDynamics(Experiment):
    name = "flight-dynamics"
    rig_kind = "quanser"
    summary = "K1, K2, K3 fitted to logged flight"
    listing = 120                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "flight": ("heli-id fit flight-dynamics {Q}flight.csv --params hover.toml -o flight.toml",
                   ("hover",)),
    }
    table_columns = ("t", "elev")
    options = (
        Option("regressors", str, "nonlinear", "the model's own nonlinear terms (Vs·cos p, cos e, "
               "Vs·cos e·sin p), or the linearised ones (Vs, 1, p)", choices=("nonlinear", "linear")),
        Option("damping", bool, True, "add the rates as regressors (viscous damping, which a "
               "closed loop correlates with the inputs)"),
        Option("window", float, 0.25, "Savitzky-Golay window for the derivatives [s]"),
        Option("max_angle", float, 0.5, "use samples with |pitch| and |elev| below this [rad]"),
    )

    def uses(self, options):
        return ("e_offset", "K_f") + quanser.GEOMETRY_KEYS

    def gives(self, options):
        return (ParamSpec("K1", "1/(V*s^2)", "pitch gain"), ParamSpec("K2", "1/(V*s^2)", "elevation gain"),
                ParamSpec("K3", "1/s^2", "travel gain"), ParamSpec("V_hover", "V", "hover voltage (applied, dead band included)"))

    def _fit(self, records, upstream, options, init):
        logs = [log_regressors(rec, upstream, options) for rec in records]
        lag = max(w for _, _, w, _ in logs)
        figs = [replace(f, name=f"flight_{k + 1}") for k, (_, _, _, f) in enumerate(logs)]
        cat = {k: tuple(np.concatenate([rows[k][i] for rows, _, _, _ in logs]) for i in range(3))
               for k in ("p", "e", "l")}
        const = np.concatenate([c for _, c, _, _ in logs])
        if cat["p"][0].size < 50:
            raise InputError(f"{records[0].label}: fewer than 50 samples near the linearisation "
                             "point (raise --max-angle?)")
        params, diags, warns, out = {}, {}, [], {}
        for key, name in (("p", "K1"), ("e", "K2"), ("l", "K3")):
            x, y, rate = cat[key]
            if np.ptp(x) == 0:
                raise InputError(f"flight-dynamics: no variation to identify {name} "
                                 "(constant input)")
            f, C, r2, X = regress(name, x, y, rate, const if name == "K2" else None, options, lag)
            out[name] = (f, C)
            params[name] = Parameter(float(f.values[0]), quanser.UNITS[name],
                                     float(math.sqrt(C[0, 0])), self.name)
            diags[f"{name}_r2"] = r2
            if r2 < 0.05:
                warns.append(f"{name}: the flight hardly excites this axis (R² = {r2:.3f}): {name} "
                             "is not determined by this log")
            if options["damping"]:
                diags[f"{name}_rate_coefficient"] = float(f.values[f.names.index("d")])
            figs.append(Figure(f"regression_{name}", *LABELS[name],
                               [Series(x[::10], y[::10], "samples", "points"),
                                Series(np.sort(x), (X @ f.values)[np.argsort(x)], "fitted")],
                               caption=f"{name} regression"))
        vs0, vs0_se = hover_voltage(*out["K2"])
        params["V_hover"] = Parameter(vs0, "V", vs0_se, self.name)
        if options["regressors"] == "nonlinear":
            # λ'' = (L4/Jλ)·Vs·cos e·sin p: linearised at hover K3 = (L4/Jλ)·Vs0
            k3c, k3c_se = params["K3"].value, params["K3"].stderr
            params["K3"] = Parameter(k3c * vs0, "1/s^2", float(math.hypot(k3c_se * vs0,
                                                                          k3c * vs0_se)), self.name)
        warns += sign_warnings(params, diags, options["damping"])
        notes, tables = self._point_mass(records[0], upstream, params, diags)
        diags.update({"n_samples": int(cat["p"][0].size), "newey_west_lag": int(lag)})
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, notes=notes,
                                figures=figs, tables=tables)

    def _point_mass(self, rec, upstream, params, diags):
        """The point-mass K1, K2, K3 of the geometry and K_f, against the fitted ones."""
        geom = geometry(rec, upstream, needed_by=self.name, required=False)
        if geom is None or "K_f" not in upstream:
            return [], []
        pm = quanser.gains(quanser.complete({**geom, "K_f": upstream.value("K_f")}))
        diags["point_mass"] = {k: pm[k] for k in ("K1", "K2", "K3")}
        table = Table("computed against fitted", ["gain", "point mass", "fitted", "stderr", "ratio"],
                      [[k, pm[k], params[k].value, params[k].stderr, params[k].value / pm[k]]
                       for k in ("K1", "K2", "K3")])
        return (["point-mass / fitted: " + ", ".join(f"{k} {pm[k]:.4g} / {params[k].value:.4g}"
                                                     for k in ("K1", "K2", "K3"))], [table])
