"""Continuous-time transfer functions by output error (``heli-id fit tf``), on any rig's log.

    Y(s)/U(s) = (b_0 s^M + … + b_M) / (s^N + a_1 s^(N−1) + … + a_N) · e^(−sτ)

with the input held between samples (zero-order hold), fitted to minimise the simulation error
as MATLAB's ``tfest`` does, from a start computed from the data (ARX on a decimated copy, then
SRIVC) and a deterministic multi-start over the denominator, so that the fit reaches the cost's
global optimum rather than the first local one (:mod:`heli_id.fitting.tf`). The initial state
is estimated (``--x0 estimate``, default) or zero; a constant output offset is estimated unless
the record starts at rest (``--offset auto``: input and output exactly 0 at the first sample,
as a log from a rig at rest with its encoders zeroed). ``--delay`` fixes an input delay [s] or
estimates it (``estimate``).

Reported: ``num_0 … num_M``, ``den_1 … den_N`` with standard errors (s²·(JᵀJ)⁻¹ of the
output-error Jacobian over every coefficient, the initial state and the offset), poles and
zeros, the simulation fit % (MATLAB ``compare``), the residual tests, and with ``--validate``
the fit % on another record (its own initial state estimated). Several ``--output`` give one
model per output (parameters ``OUTPUT_num_0`` …, ``fit_percent`` keyed by output).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError, plural
from heli_id.experiments.base import Experiment, ExperimentResult, Option, fit_diagnostics
from heli_id.fitting.residuals import Trace, check_simulation, fit_percent
from heli_id.io.params import Parameter
from heli_id.report.figures import Figure, Series, simulation_figures


def _names(options, key) -> list[str]:
    return [s.strip() for s in str(options[key] or "").split(",") if s.strip()]


def coefficient_units(yu: str, uu: str, N: int, M: int) -> tuple[list[str], list[str]]:
    """Units of b_i (multiplying s^(M−i) over s^N: [y]/[u]·s^−(N−M+i)) and of a_i (s^−i)."""
    def s_pow(k):
        return "s" if k == 1 else f"s^{k}"

    def unit(k):                       # [y]/[u]·s^−k, with the dimensionless parts dropped
        top = "1" if yu in ("", "1") or yu == uu else yu
        bottom = [b for b in ((uu if uu not in ("", "1") and uu != yu else ""),
                              s_pow(k) if k else "") if b]
        if not bottom:
            return top
        top = f"({top})" if "/" in top else top
        return f"{top}/{bottom[0]}" if len(bottom) == 1 else f"{top}/({bottom[0]}*{bottom[1]})"
    num = [unit(N - M + i) for i in range(M + 1)]
    den = [f"1/{s_pow(i)}" for i in range(1, N + 1)]
    return num, den


class Data(NamedTuple):
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    T: float
    label: str


def signals(rec, inp: str, out: str, need: int, from_rest: bool = False) -> Data:
    """The record's signals; a constant input is refused, unless the model starts from rest
    (``from_rest``, --x0 zero) and the input is not zero: a step at the first sample."""
    t = rec.uniform_time(need, f"a transfer function with {need // 10} coefficients")
    u, y = rec.signal(inp), rec.signal(out)
    if np.ptp(u) == 0 and not (from_rest and u[0] != 0):
        hint = ("give a window where the input moves" if u[0] == 0 or from_rest else
                "give a window where the input moves, or --x0 zero if the record starts at "
                "rest with the input stepped at its first sample")
        raise InputError(f"{rec.label}: column '{inp}' is constant: it excites nothing ({hint})")
    return Data(t, u, y, float(np.median(np.diff(t))), rec.label)


def nuisance_correlations(fit, coefficients: int, limit: float = 0.99) -> list[str]:
    """Coefficients the fit cannot tell from the initial state or the offset: one warning
    per coefficient, with its strongest such correlation."""
    C = np.nan_to_num(fit.correlation)
    out = []
    others = [j for j, n in enumerate(fit.names) if n.startswith("x0_") or n == "offset"]
    for i in range(coefficients):
        if not others:
            break
        j = max(others, key=lambda j: abs(C[i, j]))
        if abs(C[i, j]) > limit:
            out.append(f"{fit.names[i]} is hardly separable from {fit.names[j]} (ρ = "
                       f"{C[i, j]:+.4f}): the record's start does not tell the model's response "
                       "from its initial state; if the record starts at rest, fit with --x0 zero")
    return out


class TransferFunction(Experiment):
    name = "tf"
    rig_kind = None
    summary = "continuous-time transfer function by output error (as MATLAB tfest)"
    listing = 200                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "tf": ("heli-id fit tf {C}motor_dynamics_side.csv --input u2 --output y_azim --poles 2 "
               "--zeros 0 -o tf.toml",
               ()),
    }
    table_columns = ("t",)
    options = (
        Option("input", str, "u1", "input signal (a column of the log)", repeatable=True),
        Option("output", str, "y_elev", "output signal(s), comma separated (repeat --output): "
               "one model per output", repeatable=True),
        Option("poles", int, 2, "number of poles N"),
        Option("zeros", int, 0, "number of zeros M (M < N)"),
        Option("delay", str, "0", "input delay [s], or 'estimate'"),
        Option("x0", str, "estimate", "initial state: estimated, or zero (at rest)",
               choices=("estimate", "zero")),
        Option("offset", str, "auto", "constant output offset: estimated, none, or auto "
               "(none when the record starts at rest at 0)", choices=("auto", "estimate", "none")),
        Option("validate", str, None, "validation record (a file): fit % of the model on it",
               path=True),
    )

    def gives(self, options):
        return ()

    def _check(self, options):
        N, M = options["poles"], options["zeros"]
        if N < 1 or M < 0:
            raise InputError(f"tf: --poles {N} --zeros {M}: need at least one pole and no "
                             "negative number of zeros")
        if M >= N:
            raise InputError(f"tf: --zeros {M} with --poles {N}: a transfer function needs fewer "
                             "zeros than poles (strictly proper, as tfest estimates it)")
        d = options["delay"]
        if d != "estimate":
            try:
                if float(d) < 0:
                    raise ValueError
            except ValueError:
                raise InputError(f"tf: --delay {d!r}: give a delay in seconds (≥ 0) or "
                                 "'estimate'") from None
        return N, M, d if d == "estimate" else float(d)

    def _fit(self, records, upstream, options, init):
        N, M, delay = self._check(options)
        inp, outs = options["input"], _names(options, "output")
        if "," in str(inp):
            raise InputError(f"tf: --input {inp}: a transfer function has one input (for several "
                             "inputs, fit arx takes --input a,b)")
        rec = self.one_record(records, "estimation record")
        val = (options["validate"] or [None])
        if len(val) > 1:
            raise InputError(f"tf: the validation file holds {len(val)} runs: pick one with --run")
        res = ExperimentResult(experiment=self.name, parameters={},
                               diagnostics={"x0": options["x0"]})
        per = {}
        for out in outs:
            per[out] = self._one(res, rec, val[0], inp, out, N, M, delay, options, len(outs) > 1)
        first = per[outs[0]]
        for key in ("fit_percent", "validation_fit_percent"):
            if key in first:
                res.diagnostics[key] = (first[key] if len(outs) == 1
                                        else {o: per[o][key] for o in outs})
        for key in ("poles_continuous", "zeros_continuous", "offset", "delay_s"):
            res.diagnostics[key] = first[key] if len(outs) == 1 else {o: per[o][key] for o in outs}
        res.diagnostics["fit_percent_kind"] = "simulation"
        res.diagnostics["outputs"] = per
        return res

    def _one(self, res, rec, vrec, inp, out, N, M, delay, options, prefixed):
        """One output's model: numbers into ``res``, then its figures and validation."""
        from heli_id.fitting.tf import fit_tf

        d = signals(rec, inp, out, 10 * (2 * N + M + 2), options["x0"] == "zero")
        offset = (options["offset"] == "estimate" or options["offset"] == "auto"
                  and not (d.u[0] == 0 and d.y[0] == 0))
        units = coefficient_units(rec.unit(out), rec.unit(inp), N, M)
        try:
            m = fit_tf(d.u, d.y, d.T, N, M, x0=options["x0"], offset=offset, delay=delay,
                       units=units)
        except ValueError as e:
            raise FitError(f"tf: {e}") from None
        unstable = [p for p in m.poles if p.real >= 0]
        if unstable:
            raise FitError(f"tf: the fitted model of {out} is unstable (pole at "
                           f"{unstable[0].real:.4g}{unstable[0].imag:+.4g}j 1/s): try fewer poles, "
                           "--x0 zero, or a window without drift")
        pre = f"{out}_" if prefixed else ""
        f = m.fit
        for k, name in enumerate(f.names):
            if k < N + M + 1 or name == "delay":
                res.parameters[pre + name] = Parameter(float(f.values[k]), f.units[k],
                                                       float(f.stderr[k]), self.name)
        res.matrices[pre + "num"] = {"value": m.num.tolist(), "unit": units[0][0]}
        res.matrices[pre + "den"] = {"value": m.den.tolist(), "unit": "1"}
        fp = fit_percent(d.y, m.yhat)
        traces = [Trace(d.t, d.y, m.yhat, d.u, f"{d.label}: {out}/{inp}")]
        check = check_simulation(traces)
        diag = {**fit_diagnostics(f), **check.diagnostics(), "fit_percent": fp,
                "poles_continuous": [[float(p.real), float(p.imag)] for p in m.poles],
                "zeros_continuous": [[float(z.real), float(z.imag)] for z in m.zeros],
                "offset": "estimated" if offset else "none", "delay_s": m.delay,
                "output_offset": float(m.beta[-1]) if offset else 0.0,
                "decimation_for_start": m.starts["decimation"], **m.iterations}
        # the initial state and the offset are nuisance parameters: what the data cannot tell
        # about them alone stays in the diagnostics; about the coefficients it is a warning
        coef = [w for w in f.identifiability.warnings
                if any(k in w for k in ("num_", "den_", "delay"))]
        res.warnings.extend(f"{out}: {w}" for w in check.warnings + coef
                            + nuisance_correlations(f, N + M + 1))
        res.figures.extend(simulation_figures(f"tf_{out}", traces, check, out, rec.unit(out), inp))
        res.figures.append(pole_zero_figure(out, m))
        if vrec is not None:
            diag["validation_fit_percent"] = self._validate(res, m, vrec, inp, out)
        res.notes.append(f"{out}/{inp}: {plural(N, 'pole')}, {plural(M, 'zero')}, fit {fp:.2f} % "
                         f"(simulation, x0 "
                         f"{options['x0']}); {m.iterations['local_searches']} local searches "
                         f"from the data's starts and a {m.iterations['grid_evaluations']}-point "
                         f"grid, best from {m.iterations['best_start']}")
        return diag

    def _validate(self, res, m, vrec, inp, out) -> float:
        from heli_id.fitting.tf import simulate_on

        v = signals(vrec, inp, out, 20)
        if abs(v.T - m.setup.T) > 1e-6 * m.setup.T:
            raise InputError(f"{vrec.label}: sample time {v.T:g} s differs from the estimation "
                             f"record's {m.setup.T:g} s")
        yv, _ = simulate_on(m, v.u, v.y)
        fp = fit_percent(v.y, yv)
        if fp < 0:
            res.warnings.append(f"{out}: the model simulates the validation record {vrec.label} "
                                f"at {fp:.1f} %, worse than its mean: it does not describe that "
                                "record (another operating point, or a structure that misses "
                                "something)")
        res.figures.append(Figure(f"tf_{out}_validation", "t [s]", f"{out} [{vrec.unit(out)}]",
                                  [Series(v.t, v.y, "measured"),
                                   Series(v.t, yv, f"model ({fp:.1f} %)", "dashed")],
                                  caption=f"{v.label}: validation (initial state estimated)"))
        return fp


def pole_zero_figure(out, m) -> Figure:
    p, z = m.poles, m.zeros
    series = [Series(p.real, p.imag, "poles", "points")]
    if z.size:
        series.append(Series(z.real, z.imag, "zeros", "points"))
    return Figure(f"tf_{out}_poles", "Re s [1/s]", "Im s [rad/s]", series,
                  caption=f"{out}: poles and zeros of the transfer function")
