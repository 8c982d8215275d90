"""Moment of inertia of a twin-rotor part from pendulum swings → period, I_O, I_C.

The part swings about a pivot O at distance L from its centre of mass with small amplitude.
The period comes from a least-squares fit of a damped sinusoid c + A·e^(−σt)·cos(ωd·t + φ) to
the logged angle θ(t) (not a stopwatch); the undamped natural frequency ωn² = ωd² + σ² gives
the small-oscillation period T = 2π/ωn. Then

    I_O = m·g·L·T²/(4π²),     I_C = I_O − m·L²    (parallel-axis theorem).

Uncertainty propagated from T (the fit), m and L (metadata ``mass_stderr``, ``L_stderr``;
zero when absent, and said). Several records (swings) are combined by weighted mean of ωn.
Metadata: ``mass`` [kg], ``L`` [m], ``g`` (9.81).
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Figure, ParamSpec, Series,
                                      Table)
from heli_id.experiments.body_dynamics import dominant_period
from heli_id.fitting import nonlinear_lsq
from heli_id.io.params import Parameter


def oscillation_start(t, x, c0):
    """Period and decay rate of x − c0 from its zero crossings and successive maxima (crossings
    closer than a tenth of the median spacing are noise and are merged)."""
    y = x - c0
    cr = t[np.flatnonzero(np.diff(np.sign(y)) != 0)]
    if cr.size >= 3:
        d = np.diff(cr)
        d = d[d > 0.1 * np.median(d)]
        T = 2 * float(np.median(d)) if d.size else float(t[-1] - t[0])
    else:
        T = dominant_period(t, y)
    k = max(1, int(round(T / (t[1] - t[0]))))
    peaks = [np.max(np.abs(y[i:i + k])) for i in range(0, min(y.size, 6 * k), k)]
    peaks = [p for p in peaks if p > 0]
    sig = (math.log(peaks[0] / peaks[-1]) / ((len(peaks) - 1) * T)
           if len(peaks) > 1 and peaks[-1] < peaks[0] else 0.05)
    return T, max(sig, 1e-3)


def damped_sinusoid_fit(t, x):
    """Least squares of c + A·e^(−σt)·cos(ωd·t + φ), started from the crossings and peaks."""
    t0 = t - t[0]
    c0 = float(np.mean(x[-max(x.size // 5, 5):]))
    T, sig0 = oscillation_start(t, x, c0)
    w0 = 2 * math.pi / T
    A0 = float(x[0] - c0)

    def model(th):
        c, A, s, w, ph = th
        return c + A * np.exp(-s * t0) * np.cos(w * t0 + ph)
    fit = nonlinear_lsq(lambda th: x - model(th), [c0, A0, sig0, w0, 0.0],
                        ["c", "A", "sigma", "omega_d", "phase"],
                        ["rad", "rad", "1/s", "rad/s", "rad"], max_nfev=400, restarts=2,
                        spread=1.5)
    return fit, model


class PendulumInertia(Experiment):
    name = "pendulum-inertia"
    summary = "inertia from a pendulum swing (damped-sinusoid period, parallel axes)"
    rig_kind = "twin-rotor"
    table_columns = ("t", "theta")

    def gives(self, options):
        return (ParamSpec("period", "s", "small-oscillation period"),
                ParamSpec("I_O", "kg*m^2", "inertia about the pivot"),
                ParamSpec("I_C", "kg*m^2", "inertia about the centre of mass"))

    def _fit(self, records, upstream, options, init):
        wn, wn_se, figs, rows, fits = [], [], [], [], []
        for rec in records:
            t, th = rec.signal("t"), rec.signal("theta")
            rec.require_samples(50, "a pendulum fit")
            fit, model = damped_sinusoid_fit(t, th)
            if not fit.success:
                raise FitError(f"{rec.label}: the damped-sinusoid fit did not converge")
            s, w = fit.values[2], fit.values[3]
            n = math.sqrt(s * s + w * w)
            g = np.array([s / n, w / n])
            se = math.sqrt(g @ fit.covariance[np.ix_([2, 3], [2, 3])] @ g)
            if 2 * math.pi / w > (t[-1] - t[0]) / 2:
                raise InputError(f"{rec.label}: the record holds less than two periods")
            if abs(fit.values[1]) > 0.35:
                fits.append(f"{rec.label}: amplitude {abs(fit.values[1]):.2f} rad is not small "
                            "(period grows about A²/16): swing it less")
            wn.append(n); wn_se.append(se)
            figs.append(Figure(f"swing{len(wn)}", "t [s]", "θ [rad]",
                               [Series(t, th, "measured"), Series(t, model(fit.values),
                                                                  "damped sinusoid", "dashed")],
                               caption=f"swing {len(wn)}: T = {2 * math.pi / n:.4g} s"))
            rows.append([rec.label, 2 * math.pi / n, 2 * math.pi * se / n ** 2, fit.values[2],
                         abs(fit.values[1])])
        wn, wn_se = np.array(wn), np.array(wn_se)
        w = 1 / wn_se ** 2
        W = float(np.sum(w * wn) / np.sum(w))
        W_se = float(math.sqrt(1 / np.sum(w)))
        rec = records[0]
        m = rec.meta_float("mass", hint="mass of the part, kg")
        L = rec.meta_float("L", hint="pivot to centre of mass, m")
        g = rec.meta_float("g", 9.81)
        m_se, L_se = rec.meta_float("mass_stderr", 0.0), rec.meta_float("L_stderr", 0.0)

        def core(W_, m_, L_):
            IO = m_ * g * L_ / W_ ** 2
            return np.array([2 * math.pi / W_, IO, IO - m_ * L_ * L_])
        v = core(W, m, L)
        J = np.column_stack([(core(W + h * a, m + h * b, L + h * c) - core(W - h * a, m - h * b,
                                                                          L - h * c)) / (2 * h)
                             for (a, b, c), h in (((1, 0, 0), 1e-7 * W), ((0, 1, 0), 1e-7 * m),
                                                  ((0, 0, 1), 1e-7 * L))])
        cov = J @ np.diag([W_se ** 2, m_se ** 2, L_se ** 2]) @ J.T
        se = np.sqrt(np.diag(cov))
        params = {k: Parameter(float(val), u, float(s), self.name) for k, val, u, s in
                  zip(("period", "I_O", "I_C"), v, ("s", "kg*m^2", "kg*m^2"), se)}
        notes = []
        if m_se == 0 or L_se == 0:
            notes.append("no mass_stderr / L_stderr given: the standard errors hold the period's "
                         "uncertainty only for the missing ones")
        if v[2] <= 0:
            raise FitError(f"pendulum-inertia: I_C = {v[2]:.3g} kg·m² is not positive: check L "
                           "(pivot to centre of mass) and the mass")
        return ExperimentResult(self.name, params, {"omega_n": W, "omega_n_stderr": W_se,
                                                    "n_swings": int(wn.size)},
                                warnings=fits, notes=notes, figures=figs,
                                tables=[Table("swings", ["record", "T [s]", "stderr [s]",
                                                         "sigma [1/s]", "amplitude [rad]"], rows)])
