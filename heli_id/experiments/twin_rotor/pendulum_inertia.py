"""Moment of inertia of a twin-rotor part from pendulum swings → period, I_O, I_C.

The part swings about a pivot O at distance L from its centre of mass with small amplitude.
The period comes from a least-squares fit of a damped sinusoid c + A·e^(−σt)·cos(ωd·t + φ) to
the logged angle θ(t) (not a stopwatch); the undamped natural frequency ωn² = ωd² + σ², put
back to a vanishing amplitude (a swing of amplitude A is slower by A²/16, over the record's
mean A²: 2·10⁻⁴ at 0.06 rad, many times the fit's own error), gives the small-oscillation
period T = 2π/ωn. Then

    I_O = m·g·L·T²/(4π²),     I_C = I_O − m·L²    (parallel-axis theorem).

Uncertainty propagated from T (the fit), m and L (metadata ``mass_stderr``, ``L_stderr``;
zero when absent, and said). Several records (swings) are combined by weighted mean of ωn.
Metadata: ``mass`` [kg], ``L`` [m], ``g`` (default 9.81 m/s², :data:`heli_id.constants.GRAVITY`).
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import Experiment, ExperimentResult, ParamSpec
from heli_id.report.figures import Figure, Series, Table
from heli_id.constants import GRAVITY
from heli_id.solvers.signals.oscillation import damped_sinusoid_fit, natural_frequency
from heli_id.solvers.uncertainty import delta_method
from heli_id.io.params import Parameter


def mean_square_amplitude(fit, duration: float) -> float:
    """Mean of A(t)² over the record for A(t) = A·e^(−σt) [rad²]: a pendulum's period grows with
    its amplitude, T(A) = T0·(1 + A²/16 + …), so the small-oscillation ωn is the fitted one
    times (1 + ⟨A²⟩/16) (the next term, 11·A⁴/3072, is below 1e-5 for A < 0.35 rad)."""
    A, s = abs(fit.values[1]), fit.values[2]
    x = 2 * s * duration
    return float(A * A * (-math.expm1(-x) / x if x > 1e-9 else 1.0))


class PendulumInertia(Experiment):
    name = "pendulum-inertia"
    rig_kind = "twin-rotor"
    summary = "inertia from a pendulum swing"
    listing = 160                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "pendulum": ("heli-id fit pendulum-inertia {T}pendulum_1.csv {T}pendulum_2.csv -o "
                     "pendulum.toml",
                     ()),
    }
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
            n, se, _ = natural_frequency(fit)
            if 2 * math.pi / fit.values[3] > (t[-1] - t[0]) / 2:
                raise InputError(f"{rec.label}: the record holds less than two periods")
            n = n * (1 + mean_square_amplitude(fit, t[-1] - t[0]) / 16)
            if abs(fit.values[1]) > 0.35:
                fits.append(f"{rec.label}: amplitude {abs(fit.values[1]):.2f} rad is not small: "
                            "the A²/16 correction of the period is no longer enough; swing it "
                            "less")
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
        g = rec.meta_float("g", GRAVITY)
        m_se, L_se = rec.meta_float("mass_stderr", 0.0), rec.meta_float("L_stderr", 0.0)

        def core(x):
            W_, m_, L_ = x
            IO = m_ * g * L_ / W_ ** 2
            return np.array([2 * math.pi / W_, IO, IO - m_ * L_ * L_])
        v, cov = delta_method(core, [W, m, L], np.diag([W_se ** 2, m_se ** 2, L_se ** 2]),
                              steps=[1e-7 * W, 1e-7 * m, 1e-7 * L])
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
        return ExperimentResult(experiment=self.name, parameters=params,
                                diagnostics={"omega_n": W, "omega_n_stderr": W_se,
                                                    "n_swings": int(wn.size)},
                                warnings=fits, notes=notes, figures=figs,
                                tables=[Table("swings", ["record", "T [s]", "stderr [s]",
                                                         "sigma [1/s]", "amplitude [rad]"], rows)])
