"""Quanser flight dynamics → K1, K2, K3 fitted to logged flight (closed loop is fine).

The linearised model about hover, p'' = K1·Ṽd, e'' = K2·(Vs − Vs0), λ'' = K3·p, is fitted
directly to encoders and voltages rather than computed from the point-mass geometry (both lab
reports found those values inaccurate): p'', e'', λ'' come from a Savitzky-Golay second-derivative
filter D (window ``--window`` s, cubic), and the same D is applied to the double integral of each
regressor (D(∬u) is u smoothed exactly as D(x) smooths x''), so that the filtering does not bias
the gains. By default the regressors are the model's own terms (``--regressors nonlinear``:
e'' on Vs·cos p and cos e, λ'' on Vs·cos e·sin p, K3 then taken at hover), which removes the
bias of the small-angle form on flights that swing the arm; each equation is a least-squares regression
(e'' on [Vs, 1], which also gives Vs0 = −intercept/K2), with the rate as a further regressor
(``--damping``, default on: the viscous damping that the controller correlates with the
inputs would otherwise bias the gains). Only samples within ``--max-angle``
of the linearisation point (|p|, |e|) are used. The derivatives' smoothing correlates the
residuals, so the standard errors are Newey-West (lag one window). A logging transient of
hundreds of volts at the start is refused with the advice to trim it (``--t-start``).
When the geometry and K_f are known (``hover`` or ``elevation-static``), the point-mass K1,
K2, K3 are compared.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Figure, Option, ParamSpec,
                                      Series, Table)
from heli_id.experiments.dynamic import check_uniform
from heli_id.experiments.quanser_common import elevation, geometry, voltages
from heli_id.fitting import linear_lsq
from heli_id.io.params import Parameter
from heli_id.models import quanser


def hac_cov(X, e, lag):
    """Newey-West covariance of least-squares coefficients."""
    G = X * e[:, None]
    S = G.T @ G
    for l in range(1, lag + 1):
        w = 1 - l / (lag + 1)
        Gl = G[l:].T @ G[:-l]
        S += w * (Gl + Gl.T)
    XtX = np.linalg.inv(X.T @ X)
    return XtX @ S @ XtX


class FlightDynamics(Experiment):
    name = "flight-dynamics"
    summary = "K1, K2, K3 regressed on logged flight data"
    rig_kind = "quanser"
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
        return ("e_offset", "K_f", "V_s0") + quanser.GEOMETRY_KEYS

    def gives(self, options):
        return (ParamSpec("K1", "1/(V*s^2)", "pitch gain"), ParamSpec("K2", "1/(V*s^2)", "elevation gain"),
                ParamSpec("K3", "1/s^2", "travel gain"), ParamSpec("V_s0", "V", "hover voltage"))

    def _fit(self, records, upstream, options, init):
        from scipy.integrate import cumulative_trapezoid
        from scipy.signal import savgol_filter

        rows = {"p": [], "e": [], "l": []}
        consts = []
        lags = []
        figs = []
        for rec in records:
            t = check_uniform(rec, 200)
            dt = float(t[1] - t[0])
            vf, vb = voltages(rec)
            big = np.flatnonzero(np.abs(vf) + np.abs(vb) > 60)
            if big.size:
                raise InputError(f"{rec.label}: column 'v_f', {rec.line_of(int(big[0]))}: "
                                 f"{max(abs(vf[big[0]]), abs(vb[big[0]])):.0f} V, a logging "
                                 f"transient: trim it with --t-start {t[big[-1]] + dt:.3g}")
            p, e, lam = rec.signal("pitch"), elevation(rec, upstream), rec.signal("travel")
            win = max(7, int(round(options["window"] / dt)) | 1)
            # the same second-derivative filter D on both sides of x'' = K·u + …: D(x) against
            # D(∬u) (and D(∫x) for the damping term), so that the smoothing cancels exactly
            D = lambda z: savgol_filter(z, win, 3, deriv=2, delta=dt)
            I1 = lambda z: cumulative_trapezoid(z, dx=dt, initial=0.0)
            d2 = [D(x) for x in (p, e, lam)]
            d1 = [D(I1(x)) for x in (p, e, lam)]
            ps = savgol_filter(p, win, 3)
            keep = np.zeros(t.size, bool)
            keep[win:-win] = True
            keep &= (np.abs(ps) < options["max_angle"]) & (np.abs(e) < options["max_angle"])
            vd = D(I1(I1(vf - vb)))
            if options["regressors"] == "nonlinear":
                # the model's own terms: Je·e'' = L2·cos e + L3·Vs·cos p, Jλ·λ'' = L4·Vs·cos e·sin p
                vs = D(I1(I1((vf + vb) * np.cos(p))))
                ce = D(I1(I1(np.cos(e))))
                pr = D(I1(I1((vf + vb) * np.cos(e) * np.sin(p))))
            else:
                vs = D(I1(I1(vf + vb)))
                ce = np.ones_like(vs)
                pr = D(I1(I1(p)))
            consts.append(ce[keep])
            rows["p"].append((vd[keep], d2[0][keep], d1[0][keep]))
            rows["e"].append((vs[keep], d2[1][keep], d1[1][keep]))
            rows["l"].append((pr[keep], d2[2][keep], d1[2][keep]))
            lags.append(win)
            figs.append(Figure(f"flight_{len(figs) + 1}", "t [s]", "angle [rad]",
                               [Series(t, p, "pitch"), Series(t, e, "elevation"),
                                Series(t, lam, "travel")], caption=f"flight log {rec.label}"))
        lag = max(lags)
        cat = {k: tuple(np.concatenate([r[i] for r in v]) for i in range(3))
               for k, v in rows.items()}
        if cat["p"][0].size < 50:
            raise InputError(f"{records[0].label}: fewer than 50 samples near the linearisation "
                             "point (raise --max-angle?)")
        params, diags, tables, warns = {}, {}, [], []
        out = {}
        for key, (x, y, rate), name, with_const in (("p", cat["p"], "K1", False),
                                                     ("e", cat["e"], "K2", True),
                                                     ("l", cat["l"], "K3", False)):
            if np.ptp(x) == 0:
                raise InputError(f"flight-dynamics: no variation to identify {name} "
                                 "(constant input)")
            cols, names = [x], [name]
            if with_const:
                cols.append(np.concatenate(consts)); names.append("c")
            if options["damping"]:
                cols.append(rate); names.append("d")
            X = np.column_stack(cols)
            f = linear_lsq(X, y, names, [""] * len(names))
            r = y - X @ f.values
            C = hac_cov(X, r, lag)
            se = np.sqrt(np.diag(C))
            out[name] = (f, C)
            params[name] = Parameter(float(f.values[0]), quanser.UNITS[name], float(se[0]), self.name)
            r2 = float(1 - (r @ r) / np.sum((y - y.mean()) ** 2))
            diags[f"{name}_r2"] = r2
            if r2 < 0.05:
                warns.append(f"{name}: the flight hardly excites this axis (R² = {r2:.3f}): {name} "
                             "is not determined by this log")
            if options["damping"]:
                diags[f"{name}_rate_coefficient"] = float(f.values[names.index("d")])
            figs.append(Figure(f"regression_{name}", {"K1": "Ṽd [V]", "K2": "Vs [V]",
                                                      "K3": "pitch [rad]"}[name],
                               {"K1": "p'' [rad/s²]", "K2": "e'' [rad/s²]",
                                "K3": "λ'' [rad/s²]"}[name],
                               [Series(x[::10], y[::10], "samples", "points"),
                                Series(np.sort(x), (X @ f.values)[np.argsort(x)], "fitted")],
                               caption=f"{name} regression"))
        f2, C2 = out["K2"]
        K2, c = f2.values[:2]
        C2 = C2[:2, :2]
        vs0 = -c / K2
        g = np.array([c / K2 ** 2, -1 / K2])
        vs0_se = float(math.sqrt(g @ C2 @ g))
        params["V_s0"] = Parameter(float(vs0), "V", vs0_se, self.name)
        if options["regressors"] == "nonlinear":
            # λ'' = (L4/Jλ)·Vs·cos e·sin p: linearised at hover K3 = (L4/Jλ)·Vs0
            k3c = params["K3"].value
            k3c_se = params["K3"].stderr
            params["K3"] = Parameter(k3c * vs0, "1/s^2", float(math.hypot(k3c_se * vs0, k3c * vs0_se)),
                                     self.name)
        notes = []
        geom = geometry(records[0], upstream, needed_by=self.name, required=False)
        kf = upstream.value("K_f") if "K_f" in upstream else None
        if geom is not None and kf is not None:
            pm = quanser.gains(quanser.complete({**geom, "K_f": kf}))
            diags["point_mass"] = {k: pm[k] for k in ("K1", "K2", "K3")}
            tables.append(Table("computed against fitted", ["gain", "point mass", "fitted",
                                                            "stderr", "ratio"],
                                [[k, pm[k], params[k].value, params[k].stderr,
                                  params[k].value / pm[k]] for k in ("K1", "K2", "K3")]))
            notes.append("point-mass / fitted: " + ", ".join(
                f"{k} {pm[k]:.4g} / {params[k].value:.4g}" for k in ("K1", "K2", "K3")))
        diags["n_samples"] = int(cat["p"][0].size)
        diags["newey_west_lag"] = int(lag)
        return ExperimentResult(self.name, params, diags, warnings=warns, notes=notes,
                                figures=figs, tables=tables)
