"""Gyroscopic gain (CE150 manual 3.8) → K_gyro [N·m·s/(rad·MU)].

Standard position, main motor at a constant u1, the azimuth turned by hand back and forth
(stop, clockwise, stop, anticlockwise …). The elevation equation

    I·ψ'' = τ1(u1d) − Bψ·ψ' − τg·sin ψ − Kgyro·φ'·u1·cos ψ

is rearranged as a regression through the origin,

    τ1(u1d) − τg·sin ψ − I·ψ'' − Bψ·ψ'  =  Kgyro · φ'·u1·cos ψ

(``--method dynamic``, the default), or with ψ'' = ψ' = 0 as the manual's quasi-static balance
eq. 44 (``--method quasi-static``, biased where the body accelerates). φ', ψ' and ψ'' come
from Savitzky-Golay smoothing differentiators of y_azim and y_elev (window ``--window`` s,
cubic); samples within a window of the ends are dropped. u1d is u1 through the motor lag
(T1, n1 from the parameter files; with a constant u1 it is u1 itself).

The smoothing makes neighbouring residuals correlated, so the standard error is the
heteroscedasticity-and-autocorrelation-consistent (Newey-West) one with a lag of one window,
not the white-noise formula.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics, propagate_upstream)
from heli_id.experiments.ce150.common import angle, measured_output
from heli_id.solvers import linear_lsq
from heli_id.solvers.metrics import fit_percent
from heli_id.solvers.uncertainty import hac_covariance
from heli_id.io.params import Parameter
from heli_id.report.figures import Figure, Series

NEEDS = ("tau_g", "a1", "b1")
DYNAMIC = ("I_elev", "B_elev")


def lagged(u: np.ndarray, dt: float, T: float, n: int) -> np.ndarray:
    """u through n first-order lags of time constant T (exact discretisation, input held):
    y_k = a·y_{k−1} + (1 − a)·u_{k−1}, a = e^(−dt/T), starting settled at u_0."""
    from scipy.signal import lfilter

    a = math.exp(-dt / T)
    out = np.asarray(u, float).copy()
    for _ in range(n):
        out, _ = lfilter([0.0, 1 - a], [1.0, -a], out, zi=[out[0]])
    return out


FEWEST = 5     # samples: the shortest odd Savitzky-Golay window a cubic fits (4 coefficients)
DEFAULT_WINDOW = 0.31   # s; on a record sampled coarser than it allows: FEWEST samples


class GyroGain(Experiment):
    name = "gyro-gain"
    rig_kind = "ce150"
    summary = "gyroscopic gain K_gyro from hand-turned azimuth"
    listing = 70                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "gyro": ("heli-id fit gyro-gain {C}gyro.csv --params {RIG} -o gyro.toml",
                 ("demo",)),
    }
    table_columns = ("t",)
    options = (
        Option("method", str, "dynamic", "dynamic elevation balance, or the manual's "
               "quasi-static eq. 44", choices=("dynamic", "quasi-static")),
        Option("window", float, DEFAULT_WINDOW, "Savitzky-Golay window for the derivatives "
               f"[s], at least {FEWEST} samples (the default: widened to {FEWEST} on a "
               "coarser record)", least=(0, "a duration in s")),
    )

    def needs(self, options):
        return NEEDS + (DYNAMIC if options["method"] == "dynamic" else ())

    def uses(self, options):
        return ("k_elev", "y_elev0", "k_azim", "y_azim0", "T1", "n1")

    def gives(self, options):
        return (ParamSpec("K_gyro", "N*m*s/(rad*MU)", "gyroscopic gain"),)

    def _regress(self, records, vals, options):
        from scipy.signal import savgol_filter

        X, Y, T_all, parts = [], [], [], []
        for rec in records:
            t = rec.uniform_time(100)
            dt = float(t[1] - t[0])
            u1 = rec.signal_or_level("u1")
            ye, ve, _ = measured_output(rec, "elev", vals, self.name)
            ya, va, _ = measured_output(rec, "azim", vals, self.name)
            psi = angle(ye, "elev", ve)
            phi = angle(ya, "azim", va)
            win = int(round(options["window"] / dt))
            if win < FEWEST and options["window"] == DEFAULT_WINDOW:
                win = FEWEST            # the default on a coarse record: the shortest window
            elif win < FEWEST:
                raise InputError(f"{self.name}: option 'window' = {options['window']:g} s is "
                                 f"{win} samples of {rec.label} (dt = {dt:g} s): the cubic "
                                 f"differentiator needs at least {FEWEST}, more than a cubic's 4 "
                                 f"coefficients (a window of at least {FEWEST * dt:g} s)")
            win |= 1
            if win >= t.size:
                raise InputError(f"{rec.label}: the record is shorter than the differentiator "
                                 f"window ({options['window']} s)")
            dphi = savgol_filter(phi, win, 3, deriv=1, delta=dt)
            psi_s = savgol_filter(psi, win, 3)
            dpsi = savgol_filter(psi, win, 3, deriv=1, delta=dt)
            ddpsi = savgol_filter(psi, win, 3, deriv=2, delta=dt)
            if np.ptp(u1) > 1e-9:
                if "T1" not in vals:
                    raise InputError(f"{rec.label}: u1 varies: the motor lag (T1, n1) is needed "
                                     "from motor-dynamics")
                u1d = lagged(u1, dt, vals["T1"], int(round(vals.get("n1", 2))))
            else:
                u1d = u1
            tau1 = vals["a1"] * u1d * np.abs(u1d) + vals["b1"] * u1d
            lhs = tau1 - vals["tau_g"] * np.sin(psi_s)
            if options["method"] == "dynamic":
                lhs = lhs - vals["I_elev"] * ddpsi - vals["B_elev"] * dpsi
            x = dphi * u1 * np.cos(psi_s)
            keep = slice(win, t.size - win)
            X.append(x[keep]); Y.append(lhs[keep]); T_all.append(t[keep])
            parts.append((rec, win, dphi[keep]))
        return np.concatenate(X), np.concatenate(Y), np.concatenate(T_all), parts

    def _fit(self, records, upstream, options, init):
        vals = self.upstream_values(upstream, options)
        x, yv, t, parts = self._regress(records, vals, options)
        rate = np.concatenate([p[2] for p in parts])
        if np.max(np.abs(rate)) < 0.05:
            raise InputError(f"{records[0].label}: the azimuth was hardly turned (|φ'| < 0.05 "
                             "rad/s): turn it by hand back and forth")
        fit = linear_lsq(x[:, None], yv, ["K_gyro"], ["N*m*s/(rad*MU)"],
                         method="least squares through the origin")
        e = yv - x * fit.values[0]
        lag = max(p[1] for p in parts)
        se_hac = float(math.sqrt(hac_covariance(x, e, lag)[0, 0]))
        K = float(fit.values[0])
        if not K > 0:
            raise FitError(f"gyro-gain: K_gyro = {K:.3g} is not positive: check the sign "
                           "convention of y_azim and that the main motor ran")
        used = {k: upstream.get(k) for k in self.needs(options) + self.uses(options)
                if k in upstream and k != "n1"}

        def core(v):
            xx, yy, _, _ = self._regress(records, {**vals, **v}, options)
            return np.array([(xx @ yy) / (xx @ xx)])
        extra = float(propagate_upstream(core, used)[0, 0])
        se_total = math.sqrt(se_hac ** 2 + extra)
        params = {"K_gyro": Parameter(K, "N*m*s/(rad*MU)", se_total, self.name)}
        diags = {**fit_diagnostics(fit), "stderr_white_noise": float(fit.stderr[0]),
                 "stderr_newey_west": se_hac, "stderr_upstream": math.sqrt(extra),
                 "stderr_newey_west_lag": int(lag), "fit_percent": fit_percent(yv, x * K),
                 "fit_percent_kind": "regression", "method": options["method"],
                 "max_azimuth_rate": float(np.max(np.abs(rate)))}
        figs = [Figure("balance", "t [s]", "torque [N·m]",
                       [Series(t, yv, "τ1 − τg·sin ψ" + (" − I·ψ'' − B·ψ'" if options["method"]
                                                        == "dynamic" else "")),
                        Series(t, x * K, "K_gyro·φ'·u1·cos ψ", "dashed")],
                       caption="elevation torque balance against the gyroscopic term"),
                Figure("regression", "φ'·u1·cos ψ [rad·MU/s]", "torque [N·m]",
                       [Series(x[::5], yv[::5], "samples", "points"),
                        Series(np.sort(x), np.sort(x) * K, "fitted slope")],
                       caption="regression through the origin"),
                Figure("rate", "t [s]", "φ' [rad/s]", [Series(t, rate, "azimuth rate")],
                       caption="azimuth rate from the smoothing differentiator")]
        notes = [f"standard error from Newey-West with lag {lag} (the white-noise value "
                 f"{fit.stderr[0]:.3g} ignores the smoothing's correlation)"]
        dts = [float(np.median(np.diff(r.signal("t")))) for r in records]
        if options["window"] == DEFAULT_WINDOW and any(DEFAULT_WINDOW / d < FEWEST - 0.5
                                                        for d in dts):
            notes.append(f"window: the default {DEFAULT_WINDOW:g} s is under {FEWEST} samples "
                         f"at dt = {max(dts):g} s: widened to {FEWEST} samples (--window to "
                         "choose)")
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                notes=notes, figures=figs,
                                upstream_used=used)
