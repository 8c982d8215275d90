"""Body dynamics (CE150 manual 3.4, 3.5) → I_elev, B_elev (``--axis azim``: I_azim, B_azim).

Free damped oscillation after the body is displaced and released, at a constant command
(u1; for the azimuth the axis is inclined, u2 constant and the main motor off). Linearised
about the settled angle ψ̄:

    I·δψ'' + Bψ·δψ' + τg·cos ψ̄·δψ = 0,   ωn² = τg·cos ψ̄/I,   2ζωn = Bψ/I,

so I = τg·cos ψ̄/ωn² and Bψ = 2ζωn·I (τgext and φ̄ for the azimuth).

Methods (``--method``):

- ``peaks`` (manual 3.4.1): logarithmic decrement δ = ln(A_k/A_k+1) and period from successive
  maxima, averaged over every usable peak (those above ten times the noise), ζ = δ/√(4π² + δ²);
  standard errors from the scatter of the per-cycle values.
- ``linear``: least squares of a damped sinusoid c + A·e^(−σt)·cos(ωd·t + φ) to every sample;
  ωn² = σ² + ωd², B = 2σ·I; standard errors from that fit (delta method).
- ``nonlinear`` (default, manual 3.4.2): I, B and the initial state (ψ0, ψ'0) of
  I·ψ'' + Bψ·ψ' + τg·sin ψ = a1·u1·|u1| + b1·u1 fitted to every sample by simulation
  (CasADi grey-box, :mod:`heli_id.solvers.greybox.engine`), started from the peaks estimate.

The linear methods assume sin ψ ≈ ψ̄ + cos ψ̄·δψ: for a release amplitude A the pendulum's
period grows by about A²/16, biasing I by about A²/8. The report compares the three methods
and says when the amplitude makes the linear ones unreliable.

Several files at different command levels (manual 3.4.3: damping grows with rotor speed):
I is common, B is fitted per level and reported as ``diagnostics.B_elev_vs_u1`` (a list of
``{u1, B_elev, stderr}``) with a weighted straight line B(u) = B0 + B1·u; the parameter
``B_elev`` is that line at the median level. Standard errors include τg's uncertainty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics)
from heli_id.experiments.ce150.common import (OTHER_AXIS, angle, bounded, commands,
                                              extra_mass_torque, measured_output, require_axis,
                                              simulate_cost)
from heli_id.solvers import linear_lsq
from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord
from heli_id.solvers.greybox.engine import fit_greybox
from heli_id.solvers.signals.noise import noise_level
from heli_id.solvers.signals.oscillation import damped_sinusoid_fit, dominant_period, find_maxima
from heli_id.solvers.residuals import Trace, check_simulation
from heli_id.solvers.signals.steady import settled_value
from heli_id.solvers.uncertainty import delta_method
from heli_id.io.params import Parameter
from heli_id.models import ce150
from heli_id.report.figures import Figure, Series, Table, cost_figures, simulation_figures


class Setup(NamedTuple):
    command: str             # the constant command of the release
    gravity: str             # gravity-torque key
    a: str
    b: str                   # static-curve keys
    inertia: str
    damping: str
    config: ce150.Config


SETUPS = {
    "elev": Setup("u1", "tau_g", "a1", "b1", "I_elev", "B_elev", ce150.AZIMUTH_FIXED),
    "azim": Setup("u2", "tau_gext", "a2", "b2", "I_azim", "B_azim",
                  ce150.ELEVATION_FIXED_INCLINED),
}


@dataclass
class Estimate:
    """Inertia and damping of one release from the peaks, a damped sinusoid, or a scan."""

    I: float
    B: float
    cov: np.ndarray
    psi_bar: float
    period_s: float
    zeta: float
    amplitude: float
    n_peaks: int = 0
    log_decrement: float = float("nan")
    peak_t: np.ndarray = field(default_factory=lambda: np.array([]))
    peak_x: np.ndarray = field(default_factory=lambda: np.array([]))
    scan: bool = False
    pred: np.ndarray | None = None


@dataclass
class Release:
    """One record, ready to fit: its times, command level, measured output and angle."""

    label: str
    t: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    vals: dict[str, float]
    tau: float
    level: float
    yunit: str
    start: Estimate
    linear: Estimate | None = None


def peak_indices(t, x, noise):
    """Indices of successive maxima of the oscillation x about zero: one per period (spacing
    from the dominant spectral line), each standing out by more than ten times the noise."""
    T = dominant_period(t, x)
    idx = find_maxima(x, distance=max(1, int(0.6 * T / (t[1] - t[0]))),
                      min_prominence=5 * noise)
    idx = idx[x[idx] > 10 * noise]
    if idx.size > 1:   # successive only: stop at the first gap of more than 1.5 periods
        cut = np.flatnonzero(np.diff(t[idx]) > 1.5 * T)
        if cut.size:
            idx = idx[: cut[0] + 1]
    return idx


def _pendulum(d: float, T: float, tau: float, psi_bar: float) -> np.ndarray:
    """(I, B) from the log decrement d and the damped period T."""
    zeta = d / math.sqrt(4 * math.pi ** 2 + d * d)
    wn = 2 * math.pi / T / math.sqrt(1 - zeta ** 2)
    I = tau * math.cos(psi_bar) / wn ** 2
    return np.array([I, 2 * zeta * wn * I])


def peaks_estimate(t, psi, tau) -> Estimate:
    psi_bar = settled_value(psi)
    x = psi - psi_bar
    noise = noise_level(psi)
    idx = peak_indices(t, x, noise)
    if idx.size < 3:
        raise InputError(f"too short or too flat: {idx.size} usable peaks above ten times the "
                         f"noise ({noise:.2g} rad); displace the body further or log longer")
    A, tp = x[idx], t[idx]
    dec, per = np.log(A[:-1] / A[1:]), np.diff(tp)
    d, T = float(dec.mean()), float(per.mean())
    se_d = float(dec.std(ddof=1) / math.sqrt(dec.size)) if dec.size > 1 else float("nan")
    se_T = float(per.std(ddof=1) / math.sqrt(per.size)) if per.size > 1 else float("nan")
    est, cov = delta_method(lambda v: _pendulum(v[0], v[1], tau, psi_bar), [d, T],
                            np.diag([se_d ** 2, se_T ** 2]), steps=[1e-6 * max(abs(d), 1e-3),
                                                                    1e-6 * T])
    return Estimate(est[0], est[1], cov, psi_bar, T, d / math.sqrt(4 * math.pi ** 2 + d * d),
                    float(A[0]), int(idx.size), d, tp, A + psi_bar)


def linear_estimate(t, psi, tau, start: Estimate) -> Estimate:
    """A damped sinusoid fitted to every sample, started from the peaks."""
    wd0 = 2 * math.pi / start.period_s
    sig0 = start.zeta * wd0 / math.sqrt(1 - start.zeta ** 2)
    fit, model = damped_sinusoid_fit(t, psi, [start.psi_bar, psi[0] - start.psi_bar, sig0, wd0,
                                              0.0], max_nfev=None, restarts=8, spread=10.0)

    def core(th):
        c_, s_, w_ = th
        I = tau * math.cos(c_) / (s_ * s_ + w_ * w_)
        return np.array([I, 2 * s_ * I])
    th = fit.values[[0, 2, 3]]
    est, cov = delta_method(core, th, fit.covariance[np.ix_([0, 2, 3], [0, 2, 3])],
                            steps=1e-6 * np.maximum(np.abs(th), 1e-6))
    return Estimate(est[0], est[1], cov, float(th[0]), start.period_s, start.zeta,
                    start.amplitude, pred=model(fit.values))


def scan_estimate(rel: Release, setup: Setup, axis: str) -> Estimate:
    """Start for a heavily damped record with too few peaks: ωn and ζ from a scan of the
    simulated cost."""
    t, psi = rel.t, rel.psi
    psi_bar = settled_value(psi)
    amp = float(np.max(np.abs(psi - psi_bar)))
    if amp < 10 * noise_level(psi):
        raise InputError(f"{rel.label}: too flat: the release amplitude {amp:.2g} rad is "
                         "within ten times the noise; displace the body further")
    v = ce150.complete(rel.vals)
    if axis == "azim":
        v["K_r"] = 0.0
    U = commands(t.size, **{setup.command: rel.level})
    x0 = initial_state(axis, psi[0], setup.command, rel.level)
    best = None
    for wn in np.logspace(np.log10(0.3), np.log10(30.0), 12):
        for zeta in (0.05, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0):
            I = rel.tau * math.cos(psi_bar) / wn ** 2
            c = simulate_cost({**v, setup.inertia: I, setup.damping: 2 * zeta * wn * I}, t, U,
                              x0, setup.config, rel.y, 0 if axis == "elev" else 1)
            if best is None or c < best[0]:
                best = (c, zeta, I, 2 * zeta * wn * I, wn)
    T = 2 * math.pi / best[4]
    if T > (t[-1] - t[0]):
        raise InputError(f"{rel.label}: too short: the record is shorter than one period of "
                         f"the oscillation (about {T:.3g} s)")
    return Estimate(best[2], best[3], np.full((2, 2), np.nan), psi_bar, T, best[1], amp,
                    scan=True)


def initial_state(axis: str, angle0: float, command: str, level: float) -> np.ndarray:
    return ce150.state(**{axis: angle0, command: level})


def prepare(rec, axis: str, setup: Setup, base, method: str) -> Release:
    t = rec.uniform_time()
    u = rec.signal_or_level(setup.command)
    if np.ptp(u) > 1e-9:
        raise InputError(f"{rec.label}: '{setup.command}' changes during the record: "
                         "body-dynamics needs a constant command (use --t-start/--t-end)")
    y, vals, yunit = measured_output(rec, axis, base, "body-dynamics")
    M = extra_mass_torque(rec, axis)
    if np.ptp(M) > 0:
        raise InputError(f"{rec.label}: 'delta_m' must be one value per record")
    tau = vals[setup.gravity] + float(M[0])
    vals[setup.gravity] = tau
    psi = angle(y, axis, vals)
    rel = Release(rec.label, t, y, psi, vals, tau, float(u[0]), yunit, None)
    try:
        rel.start = peaks_estimate(t, psi, tau)
    except InputError as e:
        if method != "nonlinear":
            raise InputError(f"{rec.label}: {e} (the nonlinear method needs no peaks)") from None
        rel.start = scan_estimate(rel, setup, axis)
    if method in ("linear", "nonlinear") and not rel.start.scan:
        rel.linear = linear_estimate(t, psi, tau, rel.start)
    return rel


class Level(NamedTuple):
    u: float                 # command level [MU]
    B: float
    se: float


def nonlinear_fit(rels: list[Release], axis: str, setup: Setup, options, init, up_se):
    """I (shared), B (per level) and each release's initial angle and rate by simulation."""
    vals = ce150.complete(rels[0].vals)
    multi = len(rels) > 1
    vals[setup.inertia] = init.get(setup.inertia, float(np.mean([r.start.I for r in rels])))
    vals[setup.damping] = ([init.get(setup.damping, r.start.B) for r in rels] if multi else
                           init.get(setup.damping, rels[0].start.B))
    if len(set(np.round([r.tau for r in rels], 15))) > 1:
        raise InputError("body-dynamics: the records carry different extra masses; fit them "
                         "separately")
    if axis == "azim":
        vals["K_r"] = 0.0
    free = ce150.free_states(axis, f"{axis}_rate")
    recs = [GreyBoxRecord(r.t, commands(r.t.size, **{setup.command: r.level}), r.y[:, None],
                          initial_state(axis, r.psi[0], setup.command, r.level), free, r.label)
            for r in rels]
    out = (0 if axis == "elev" else 1,)
    prob = GreyBoxProblem(ce150.ode(setup.config), ce150.output(setup.config, out), ce150.PARAMS,
                          vals, [setup.inertia, setup.damping], ce150.UNITS, recs,
                          local=(setup.damping,) if multi else (),
                          lower=bounded("body-dynamics", init, {setup.inertia: 1e-7,
                                                                 setup.damping: 1e-8}),
                          state_names=ce150.STATES, state_units=ce150.STATE_UNITS,
                          upstream_se=up_se)
    g = fit_greybox(prob, shooting=options["shooting"])
    res = g.result
    if not res.success:
        raise FitError(f"body-dynamics: the nonlinear fit did not converge "
                       f"({g.solver_status}); try --method peaks or --init {setup.inertia}=…")
    if res.at_bound:
        raise FitError(f"body-dynamics: {', '.join(res.at_bound)} at its bound: the "
                       "record does not support the model")
    bad = [w for w in res.identifiability.warnings if setup.inertia in w or setup.damping in w]
    if bad:
        raise FitError("body-dynamics: " + "; ".join(bad))
    return g


def linear_levels(rels: list[Release], key: str, tau_se: float):
    """I (weighted mean over the releases) and B per level from the peaks or linear method;
    τg's relative uncertainty added to both."""
    est = [r.start if key == "peaks" else r.linear for r in rels]
    Is = np.array([e.I for e in est])
    wts = 1 / np.where((v := np.array([e.cov[0, 0] for e in est])) > 0, v, np.nan)
    if np.all(np.isfinite(wts)):
        I_val, I_se = float(np.sum(wts * Is) / np.sum(wts)), float(math.sqrt(1 / np.sum(wts)))
    else:
        I_val, I_se = float(Is.mean()), float("nan")
    rel_tau = tau_se / rels[0].tau if rels[0].tau else 0.0
    levels = [Level(r.level, float(e.B), math.hypot(math.sqrt(max(e.cov[1, 1], 0)),
                                                     e.B * rel_tau)) for r, e in zip(rels, est)]
    return I_val, math.hypot(I_se, I_val * rel_tau), levels


def damping_line(levels: list[Level], cmd: str, Bkey: str, experiment: str):
    """B at one level, or the weighted line B(u) = B0 + B1·u over several, at the median level:
    (parameter, diagnostics, notes, figures)."""
    if len(levels) == 1:
        return Parameter(levels[0].B, "N*m*s", levels[0].se, experiment), {}, [], []
    U = np.array([p.u for p in levels])
    Bv = np.array([p.B for p in levels])
    Bse = np.array([p.se for p in levels])
    diags = {f"{Bkey}_vs_{cmd}": [{cmd: float(u), Bkey: float(b), "stderr": float(se)}
                                  for u, b, se in levels]}
    if np.unique(np.round(U, 9)).size < 2:
        return (Parameter(float(np.mean(Bv)), "N*m*s", float(np.sqrt(np.sum(Bse ** 2)) / Bse.size),
                          experiment), diags, [], [])
    line = linear_lsq(np.column_stack([np.ones_like(U), U]), Bv, ["B0", "B1"],
                      ["N*m*s", "N*m*s/MU"], weights=1 / Bse ** 2,
                      sigma_known=True)   # per-level standard errors are known
    um = float(np.median(U))
    xv = np.array([1.0, um])
    diags[f"{Bkey}_line"] = {"B0": float(line.values[0]), "B0_stderr": float(line.stderr[0]),
                             "B1": float(line.values[1]), "B1_stderr": float(line.stderr[1]),
                             "at": um}
    notes = [f"{Bkey} grows by {line.values[1]:.3g} ± {line.stderr[1]:.2g} N·m·s per MU of "
             f"{cmd}; {Bkey} is the line at the median level {um:.3g} MU"]
    uu = np.linspace(U.min(), U.max(), 50)
    figs = [Figure(f"{Bkey}_vs_{cmd}", f"{cmd} [MU]", f"{Bkey} [N*m*s]",
                   [Series(U, Bv, "per level", "errorbar", yerr=Bse),
                    Series(uu, line.values[0] + line.values[1] * uu, "weighted line")],
                   caption="damping against the command (manual 3.4.3)")]
    return (Parameter(float(xv @ line.values), "N*m*s", float(math.sqrt(xv @ line.covariance @ xv)),
                      experiment), diags, notes, figs)


def method_comparison(rels: list[Release], I_val: float, nonlinear_B):
    """The methods' estimates side by side, and whether the release amplitude makes the
    linearised methods unreliable: (diagnostics, notes)."""
    comp = {}
    usable = [r for r in rels if not r.start.scan]
    if usable:
        comp["peaks"] = [(r.start.I, r.start.B) for r in usable]
    if any(r.linear is not None for r in usable):
        comp["linear"] = [(r.linear.I, r.linear.B) for r in usable if r.linear is not None]
    if nonlinear_B is not None:
        comp["nonlinear"] = [(I_val, b) for b in nonlinear_B]
    amp = max(r.start.amplitude for r in rels)
    diags = {"release_amplitude_rad": amp, "linearisation_bias_I": amp ** 2 / 8,
             "methods": {m: {"I": float(np.mean([a for a, _ in v])), "B": [float(b) for _, b in v]}
                         for m, v in comp.items()}}
    notes = []
    if "nonlinear" in comp and "peaks" in comp:
        dI = abs(diags["methods"]["peaks"]["I"] - I_val) / I_val
        diags["peaks_vs_nonlinear_I"] = dI
        if amp ** 2 / 8 > 0.01 or dI > 0.03:
            notes.append(f"release amplitude {amp:.3g} rad: the linearised methods (peaks, "
                         f"linear) are biased by about {100 * amp ** 2 / 8:.1f} % in I "
                         f"(peaks differ from nonlinear by {100 * dI:.1f} %); the nonlinear fit "
                         "does not assume small angles")
        else:
            notes.append(f"peaks and nonlinear agree on I to {100 * dI:.2f} % (release "
                         f"amplitude {amp:.3g} rad: the linearisation holds)")
    return diags, notes


def release_figures(rels: list[Release], axis: str, cmd: str, key: str) -> list[Figure]:
    figs = []
    for k, r in enumerate(rels):
        ser = [Series(r.t, r.psi, "measured")]
        if key == "linear":
            ser.append(Series(r.t, r.linear.pred, "damped sinusoid", "dashed"))
        ser.append(Series(r.start.peak_t, r.start.peak_x, "peaks used", "points"))
        figs.append(Figure(f"oscillation{k + 1}", "t [s]", f"{axis} [rad]", ser,
                           caption=f"{r.label}: free oscillation at {cmd} = {r.level:.3g} MU"))
    return figs


def level_table(levels: list[Level], rels: list[Release], cmd: str, Bkey: str) -> Table:
    return Table("per level", [f"{cmd} [MU]", f"{Bkey} [N*m*s]", "stderr [N*m*s]", "peaks",
                               "log decrement", "period [s]"],
                 [[lv.u, lv.B, lv.se, r.start.n_peaks, r.start.log_decrement, r.start.period_s]
                  for lv, r in zip(levels, rels)])


class BodyDynamics(Experiment):
    name = "body-dynamics"
    rig_kind = "ce150"
    summary = "inertia and damping I_elev, B_elev (--axis azim) from a release"
    uses_init = True
    listing = 40                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "body": ("heli-id fit body-dynamics {C}body_dynamics_03.csv {C}body_dynamics_06.csv "
                 "{C}body_dynamics_09.csv --params motor.toml -o body.toml",
                 ("motor",)),
        "body_azim": ("heli-id fit body-dynamics {C}body_dynamics_azim.csv --axis azim --params "
                      "motor_side.toml -o body_azim.toml",
                      ("motor_side",)),
    }
    table_columns = ("t",)
    options = (
        Option("axis", str, "elev", "elevation (I_elev, B_elev) or inclined azimuth "
               "(I_azim, B_azim)", choices=("elev", "azim")),
        Option("method", str, "nonlinear", "peaks (log decrement), linear (damped sinusoid) "
               "or nonlinear (CasADi simulation fit)", choices=("peaks", "linear", "nonlinear")),
        Option("shooting", str, "auto", "single or multiple shooting for the nonlinear fit "
               "(auto: single, lifted to multiple when that fails)",
               choices=("auto", "single", "multiple")),
    )

    def check_record(self, record, options):
        require_axis(record, options["axis"], OTHER_AXIS[options["axis"]])

    def needs(self, options):
        s = SETUPS[options["axis"]]
        return (s.gravity, s.a, s.b)

    def uses(self, options):
        a = options["axis"]
        return (f"k_{a}", f"y_{a}0")

    def gives(self, options):
        s = SETUPS[options["axis"]]
        return (ParamSpec(s.inertia, "kg*m^2", "moment of inertia"),
                ParamSpec(s.damping, "N*m*s", "viscous damping"))

    def _fit(self, records, upstream, options, init):
        axis, method = options["axis"], options["method"]
        setup = SETUPS[axis]
        base = self.upstream_values(upstream, options)
        rels = [prepare(rec, axis, setup, base, method) for rec in records]
        warns, diags, figs, deferred = [], {"method": method}, [], []
        if method == "nonlinear":
            up_se = upstream.stderrs(self.needs(options) + self.uses(options))
            g = nonlinear_fit(rels, axis, setup, options, init, up_se)
            I_val, I_se, levels = self._nonlinear_levels(g, rels, setup)
            traces = [Trace(r.t, r.y, yp[:, 0], None, f"{r.label} ({setup.command} = "
                            f"{r.level:.3g} MU)") for r, yp in zip(rels, g.predictions)]
            check = check_simulation(traces, unit=rels[0].yunit)
            ylabel = f"y_{axis}" if rels[0].yunit == "MU" else axis
            figs += simulation_figures("oscillation", traces, check, ylabel, rels[0].yunit,
                                       setup.command)
            diags.update({**check.diagnostics(), **fit_diagnostics(g.result),
                          "shooting": g.shooting, "iterations": g.iterations, "method": method})
            warns += check.warnings
            per_record = {f"{setup.damping}[{k}]": tr.label for k, tr in enumerate(traces)}
            deferred.append(lambda: cost_figures(g.slices(), dict(zip(g.result.names,
                                                                      g.result.units)),
                                                 per_record))
        else:
            key = "peaks" if method == "peaks" else "linear"
            I_val, I_se, levels = linear_levels(rels, key, upstream.get(setup.gravity).stderr or 0.0)
            figs += release_figures(rels, axis, setup.command, key)
            diags["n_obs"] = int(sum(r.t.size for r in rels))
        cdiags, notes = method_comparison(rels, I_val, [lv.B for lv in levels]
                                          if method == "nonlinear" else None)
        diags.update(cdiags)
        B, ldiags, lnotes, lfigs = damping_line(levels, setup.command, setup.damping, self.name)
        diags.update(ldiags)
        params = {setup.inertia: Parameter(I_val, "kg*m^2", I_se, self.name), setup.damping: B}
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, notes=notes + lnotes,
                                figures=figs + lfigs,
                                tables=[level_table(levels, rels, setup.command, setup.damping)],
                                upstream_used=self.upstream_used(upstream, options),
                                deferred=deferred)

    @staticmethod
    def _nonlinear_levels(g, rels, setup):
        res, ii = g.result, g.param_index
        I_val = float(res.values[ii[setup.inertia][0]])
        # includes the upstream parameters (the engine's propagation)
        I_se = float(res.stderr[ii[setup.inertia][0]])
        levels = []
        for k, r in enumerate(rels):
            j = ii[setup.damping][k] if len(ii[setup.damping]) > 1 else ii[setup.damping][0]
            levels.append(Level(r.level, float(res.values[j]), float(res.stderr[j])))
        return I_val, I_se, levels
