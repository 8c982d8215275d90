"""Continuous-time transfer functions by output error (``heli-id fit tf``), on any rig's log.

    Y(s)/U(s) = (b_0 s^M + … + b_M) / (s^N + a_1 s^(N−1) + … + a_N) · e^(−sτ)

with the input held between samples (zero-order hold), fitted to minimise the simulation error
as MATLAB's ``tfest`` does, from a start computed from the data (ARX on a decimated copy, then
SRIVC) and a deterministic multi-start over the denominator, so that the fit reaches the cost's
global optimum rather than the first local one (:mod:`heli_id.kinds.tf`). The initial state
is estimated (``--x0 estimate``, default) or zero; a constant output offset is estimated unless
the record starts at rest (``--offset auto``: input and output exactly 0 at the first sample,
as a log from a rig at rest with its encoders zeroed). ``--delay`` fixes an input delay [s] or
estimates it (``estimate``).

Reported: ``num_0 … num_M``, ``den_1 … den_N`` with standard errors (s²·(JᵀJ)⁻¹ of the
output-error Jacobian over every coefficient, the initial state and the offset; when the
residuals fail the whiteness test, as an output-error fit's coloured residuals do, the
Newey-West sandwich over their correlation length instead, the white-noise ones kept in the
diagnostics as ``stderr_white``), the estimated output offset with its standard error, poles
and zeros, the simulation fit % (MATLAB ``compare``), the residual tests, a warning when the
output leads the input (input and output swapped?), and with ``--validate``
the fit % on another record (its own initial state estimated). Several ``--output`` give one
model per output (parameters ``OUTPUT_num_0`` …, ``fit_percent`` keyed by output).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError, plural
from heli_id.experiments.base import Experiment, ExperimentResult, Option, fit_diagnostics, names
from heli_id.kinds.base import as_written, check_repeated, parameters_unit
from heli_id.kinds.validating import (check_columns, check_delay, record_figure,
                                      same_sample_time, validate_options, validation_inputs,
                                      x0_mode)
from heli_id.solvers.residuals import Trace, check_simulation, residual_input_lag
from heli_id.solvers.metrics import fit_percent
from heli_id.solvers.validation_records import carry_over_warnings, validation_record
from heli_id.io.params import Parameter
from heli_id.report.figures import pole_zero_figure, simulation_figures


def _names(options, key) -> list[str]:
    return names(options[key])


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


MAX_POLES = 20          # a continuous-time tf beyond it: its grid search and conditioning fail
MAX_DELAY_S = 3600.0    # an input delay past an hour: no lab record holds its response


class Data(NamedTuple):
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    T: float
    label: str


def signals(rec, inp: str, out: str, need: int, from_rest: bool = False) -> Data:
    """The record's signals; a constant input is refused, unless the model starts from rest
    (``from_rest``, --x0 zero) and the input is not zero: a step at the first sample."""
    t = rec.uniform_time(need, f"a transfer function with {need // 10} coefficients",
                         any_rate=True)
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
    uses_init = True
    no_start = "the numerator, initial state and offset are solved exactly for each denominator"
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
        Option("poles", int, 2, f"number of poles N (1 to {MAX_POLES})", bounds=(1, MAX_POLES)),
        Option("zeros", int, 0, "number of zeros M (M < N)", bounds=(0, MAX_POLES - 1)),
        Option("delay", str, "0", "input delay [s], or 'estimate'"),
        Option("x0", str, "estimate", "initial state: estimated, or zero (at rest)",
               choices=("estimate", "zero")),
        Option("offset", str, "auto", "constant output offset: estimated, none, or auto "
               "(none when the record starts at rest at 0)", choices=("auto", "estimate", "none")),
    ) + validate_options()

    def gives(self, options):
        return ()

    def init_names(self, options):
        """den_1 … den_N (OUTPUT_den_k with several outputs): a start for the denominator,
        searched beside the data's starts (the numerator is solved exactly for each)."""
        outs = _names(options, "output")
        pre = [f"{o}_" for o in outs] if len(outs) > 1 else [""]
        return tuple(f"{p}den_{i}" for p in pre for i in range(1, options["poles"] + 1))

    def check_record(self, record, options):
        check_columns(record, self.name, options)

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
                if not 0 <= float(d) <= MAX_DELAY_S:
                    raise ValueError
            except ValueError:
                raise InputError(f"tf: --delay {d!r}: give a delay in seconds (0 to "
                                 f"{MAX_DELAY_S:g}) or 'estimate'") from None
        return N, M, d if d == "estimate" else float(d)

    def _fit(self, records, upstream, options, init):
        N, M, delay = self._check(options)
        ins, outs = _names(options, "input"), _names(options, "output")
        if len(ins) != 1:
            raise InputError(f"tf: --input {','.join(ins)}: a transfer function has one input "
                             "(for several inputs, fit arx takes --input a,b)")
        inp = ins[0]
        rec = self.one_record(records, "estimation record")
        if delay != "estimate":
            check_delay("tf", delay, [rec], inputs=[inp])
        res = ExperimentResult(experiment=self.name, parameters={},
                               diagnostics={"x0": options["x0"]})
        res.warnings.extend(w for w in [rec.time_hint()] if w)
        per, models = {}, {}
        for out in outs:
            pre = f"{out}_" if len(outs) > 1 else ""
            start = {i: init[f"{pre}den_{i}"] for i in range(1, N + 1) if f"{pre}den_{i}" in init}
            per[out], models[out] = self._one(res, rec, inp, out, N, M, delay, options,
                                              len(outs) > 1, start)
        first = per[outs[0]]
        for key in ("fit_percent", "poles_continuous", "zeros_continuous", "offset", "delay_s",
                    "stderr_kind"):
            res.diagnostics[key] = first[key] if len(outs) == 1 else {o: per[o][key] for o in outs}
        for key in ("stderr_white", "output_offset", "output_offset_stderr"):
            if len(outs) == 1 and key in first:
                res.diagnostics[key] = first[key]
        lags = {o: per[o]["residual_input_lag_s"] for o in outs if "residual_input_lag_s" in per[o]}
        if lags:
            res.diagnostics["residual_input_lag_s"] = lags[outs[0]] if len(outs) == 1 else lags
        res.diagnostics["fit_percent_kind"] = "simulation"
        if rec.has("t"):                # the times the fit used (the report's fit table)
            t = rec.signal("t")
            res.diagnostics["estimation_windows_s"] = [[float(t[0]), float(t[-1])]]
        res.diagnostics["outputs"] = per
        vrecs = validation_inputs(options)
        if vrecs:
            mode = x0_mode(options)
            records = [self._validate(res, models, v, inp, mode) for v in vrecs]
            res.diagnostics["validation"] = [r.to_json() for r in records]
            # the first record's fit % under the key models-and-linear.md names (kept for scripts)
            res.diagnostics["validation_fit_percent"] = records[0].fit_percent
            res.warnings.extend(carry_over_warnings(res.diagnostics["fit_percent"], records))
        return res

    def _one(self, res, rec, inp, out, N, M, delay, options, prefixed, start=None):
        """One output's model: numbers into ``res``, then its figures and validation;
        ``start``: {k: den_k} from --init."""
        from heli_id.kinds.tf import fit_tf
        from heli_id.solvers.uncertainty import coloured_residual_errors

        d = signals(rec, inp, out, 10 * (2 * N + M + 2), options["x0"] == "zero")
        offset = (options["offset"] == "estimate" or options["offset"] == "auto"
                  and not (d.u[0] == 0 and d.y[0] == 0))
        if offset and options["x0"] == "zero" and options["offset"] == "auto":
            res.warnings.append(
                f"{out}: --x0 zero with an output offset estimated (--offset auto: the record "
                f"does not start at rest at 0): the model starts at rest at that offset; "
                "--offset none starts it at 0")
        units = coefficient_units(rec.unit(out), rec.unit(inp), N, M)
        try:
            m = fit_tf(d.u, d.y, d.T, N, M, x0=options["x0"], offset=offset, delay=delay,
                       units=units, start=start)
        except ValueError as e:
            raise FitError(f"tf: {e}") from None
        fp = fit_percent(d.y, m.yhat)
        swapped = swap_signs(d, m, fp, inp, out)
        unstable = [p for p in m.poles if p.real >= 0]
        if unstable:
            raise FitError(f"tf: the fitted model of {out} is unstable (pole at "
                           f"{unstable[0].real:.4g}{unstable[0].imag:+.4g}j 1/s): try fewer poles, "
                           "--x0 zero, or a window without drift" + (f"; {swapped}" if swapped
                                                                      else ""))
        traces = [Trace(d.t, d.y, m.yhat, d.u, f"{d.label}: {out}/{inp}")]
        check = check_simulation(traces, unit=rec.unit(out))
        f, kind = coloured_residual_errors(m.fit, check.tests["autocorrelation"]["white"])
        pre = f"{out}_" if prefixed else ""
        for k, name in enumerate(f.names):
            if k < N + M + 1 or name == "delay":
                res.parameters[pre + name] = Parameter(float(f.values[k]), f.units[k],
                                                       float(f.stderr[k]), self.name)
        for key, v in (("num", m.num), ("den", m.den)):     # coefficients of several units
            res.matrices[pre + key] = {"value": v.tolist(),
                                       "unit": parameters_unit(f"{pre}{key}_")}
        res.matrices[pre + "x0"] = {"value": initial_coefficients(m).tolist(),
                                    "unit": rec.unit(out)}
        diag = {**fit_diagnostics(f), **kind, **check.diagnostics(), "fit_percent": fp,
                "poles_continuous": [[float(p.real), float(p.imag)] for p in m.poles],
                "zeros_continuous": [[float(z.real), float(z.imag)] for z in m.zeros],
                "offset": "estimated" if offset else "none", "delay_s": m.delay,
                "output_offset": float(m.beta[-1]) if offset else 0.0,
                "decimation_for_start": m.starts["decimation"], "sample_time_s": d.T,
                **m.iterations}
        if offset:
            diag["output_offset_stderr"] = f.se("offset")
        lag = dead_time_hint(d, m, out, inp, delay == "estimate")
        if lag is not None:
            diag["residual_input_lag_s"] = lag[0]
            res.warnings.append(lag[1])
        # the initial state and the offset are nuisance parameters: what the data cannot tell
        # about them alone stays in the diagnostics; about the coefficients it is a warning
        coef = [w for w in f.identifiability.warnings
                if any(k in w for k in ("num_", "den_", "delay"))]
        res.warnings.extend(f"{out}: {w}" for w in check.warnings + coef
                            + nuisance_correlations(m.fit, N + M + 1)   # the design's
                            + ([swapped] if swapped else []))
        res.figures.extend(simulation_figures(f"tf_{out}", traces, check, out, rec.unit(out), inp))
        res.figures.append(pole_zero_figure(f"tf_{out}_poles", m.poles, m.zeros, caption=f"{out}: "
                                            "poles (×) and zeros (○) of the transfer function"))
        gu = (rec.unit(out), rec.unit(inp))
        res.deferred.append(lambda d=d, m=m, out=out, gu=gu: bode_of_tf(d, m, out, inp, gu))
        res.notes.extend(fit_note(out, inp, N, M, fp, options["x0"], m, f, rec.unit(out), kind))
        return diag, m

    def _validate(self, res, models, vrec, inp, mode):
        """Every output's model simulated on one validation record (its initial state by
        ``mode``): the record's ValidationRecord, its figures into ``res``."""
        ys, yh = {}, {}
        for out, m in models.items():
            t = vrec.uniform_time(20, "a validation record", any_rate=True)
            v = Data(t, vrec.signal(inp), vrec.signal(out), float(np.median(np.diff(t))),
                     vrec.label)
            same_sample_time(vrec, m.setup.T, v.T)
            ys[out], yh[out] = v.y, simulate_tf(m.num, m.den, m.delay, v.T, v.u, v.y, mode,
                                                initial_coefficients(m), fitted_offset(m),
                                                m.setup.offset)
        rec = validation_record(file=vrec.label, t=v.t, y=ys, yhat=yh, x0=mode,
                                single=len(models) == 1, units={o: vrec.unit(o) for o in models})
        for out in models:
            res.figures.append(record_figure(f"tf_{out}", rec, v.t, ys[out], yh[out], out,
                                             vrec.unit(out)))
        return rec


def initial_coefficients(m) -> np.ndarray:
    """The fitted initial state as the coefficients c_j of the free response Σ c_j f_j(k)
    (f_j the impulse response of z^(−j)/D(z) at the record's sample time; zeros with
    --x0 zero): ``[matrices.x0]``, in the output's unit."""
    N, M = m.setup.N, m.setup.M
    return np.asarray(m.beta[M + 1:M + 1 + N], float) if m.setup.x0 == "estimate" else \
        np.zeros(N)


def fitted_offset(m) -> float:
    return float(m.beta[-1]) if m.setup.offset else 0.0


def simulate_tf(num, den, delay, T, u, y, mode, c, offset, with_offset):
    """num/den (delay [s]) on the input u sampled every T (ZOH). Initial state and offset by
    ``mode``: estimate (both by least squares on y, as MATLAB ``compare``), fit (``c`` and
    ``offset``, the estimation record's), zero (rest, the estimation record's offset)."""
    from heli_id.kinds.tf import free_basis, regressors, solve_linear

    num, den = np.asarray(num, float), np.asarray(den, float)
    u, y = np.asarray(u, float), np.asarray(y, float)
    if mode not in ("estimate", "fit", "zero"):
        raise InputError(f"tf: initial state {mode!r}: choose estimate, fit or zero")
    with np.errstate(over="ignore", invalid="ignore"):   # an overflow: the caller refuses it
        forced = regressors(den, u, T, num.size - 1, "zero", delay) @ num
        if mode == "zero":
            return forced + offset
        F = free_basis(den, T, u.size)
        if not (np.all(np.isfinite(forced)) and np.all(np.isfinite(F))):
            return forced + F.sum(axis=1)       # non-finite where the simulation overflows
        if mode == "fit":
            return forced + F @ np.asarray(c, float) + offset
        G = np.column_stack([F, np.ones(u.size)]) if with_offset else F
        return forced + G @ solve_linear(G, y - forced)[0]


def dead_time_hint(d, m, out, inp, estimated: bool = False):
    """(lag [s], warning) when the simulation residuals correlate with the input most, and
    beyond the 99 % band, at a lag past the model's delay (a dead time it lacks); the advice
    to estimate the delay only where it was not (``estimated``)."""
    beyond = int(round(m.delay / d.T))
    peak = residual_input_lag(d.y - m.yhat, d.u, beyond)
    if peak is None:
        return None
    k, r, band = peak
    return k * d.T, (f"{out}: the residuals correlate most with {inp} {k * d.T:.4g} s earlier "
                     f"(r = {r:+.2f}, 99 % band of the largest lag ±{band:.2f}), beyond the model's delay of "
                     f"{m.delay:.4g} s: " + (
                         "the estimated delay does not take it up: more poles or zeros "
                         "(--poles, --zeros), or a window without what the model lacks "
                         "(--t-start, --t-end)?" if estimated else
                         "a dead time the model lacks? fit with --delay estimate"))


def bode_of_tf(d, m, out, inp, units):
    """The model's Bode over the data's frequency response (a report's figures)."""
    from heli_id.kinds.bode import gain_unit, tf_bode

    return tf_bode(f"tf_{out}", d.u, d.y, m.num, m.den, m.delay, d.T, title=f"{out}/{inp}",
                   unit=gain_unit(*units))


def fit_note(out, inp, N, M, fp, x0, m, f, yu, kind) -> list[str]:
    """The fit's line (with the estimated output offset and its standard error beside the fit
    %: an offset changes the fit % a user compares), and which standard errors are given."""
    from heli_id.report.document import value_text

    off = (f", output offset {value_text(Parameter(f['offset'], yu, f.se('offset'), ''))} "
           "estimated"
           if "offset" in f.names else "")
    notes = [f"{out}/{inp}: {plural(N, 'pole')}, {plural(M, 'zero')}, fit {fp:.2f} % "
             f"(simulation, x0 {x0}{off}); {m.iterations['local_searches']} local searches "
             f"from the data's starts and a {m.iterations['grid_evaluations']}-point grid, best "
             f"from {m.iterations['best_start']}"]
    if "stderr_white" in kind:
        notes.append(f"{out}: standard errors are {kind['stderr_kind']}; the white-noise ones "
                     "are in the appendix and the parameter file (stderr_white)")
    return notes


def swap_signs(d: Data, m, fp: float, inp: str, out: str) -> str:
    """"input and output swapped?" when the output leads the input (the cross-correlation of
    their increments peaks at a negative lag, above the 99 % band of white noise and above
    every non-negative lag) or when the model reproduces the output exactly with a pole beyond
    the Nyquist frequency (the inverse of a smoother plant: the output follows the input)."""
    from heli_id.solvers.residuals import Z99, xcorr

    du, dy = np.diff(d.u), np.diff(d.y)
    lags = np.arange(-25, 26)
    r = np.abs(xcorr(dy, du, lags))
    k = int(np.argmax(r))
    leads = lags[k] < 0 and r[k] > Z99 / np.sqrt(du.size) and r[k] > r[lags >= 0].max()
    fast = m.poles.size and float(np.abs(m.poles).max()) > np.pi / d.T and fp > 99.0
    if not (leads or fast):
        return ""
    why = (f"'{out}' leads '{inp}' by {-lags[k]} samples" if leads else
           f"a pole at {float(np.abs(m.poles).max()):.4g} rad/s, beyond the Nyquist frequency "
           f"{np.pi / d.T:.4g} rad/s, reproduces '{out}' at {fp:.2f} %")
    return (f"input and output swapped? {why}: a model's output follows its input; check "
            f"--input {inp} --output {out}")


def stored_tf(path: str, params, pre: str, out: str, diag) -> dict[str, np.ndarray]:
    """One output's num, den (and x0) of a fit tf file, read through the kind's schema: den
    monic of at most MAX_POLES poles, fewer zeros than poles, x0 one entry per pole, a
    delay of 0 to MAX_DELAY_S, the coefficients' units in powers of 1/s, the matrices'
    entries equal to the num_i, den_k parameters they repeat; one line else."""
    mats = {k: np.asarray(params.matrices[pre + k]["value"], float)
            for k in ("num", "den", "x0") if pre + k in params.matrices}
    if "num" not in mats or "den" not in mats:
        raise InputError(f"{path}: no transfer function of {out} ([matrices.{pre}num], "
                         f"[matrices.{pre}den])")
    num, den = mats["num"], mats["den"]
    where = f"{path}: [matrices.{pre}"
    if den.ndim != 1 or not 2 <= den.size <= MAX_POLES + 1 or den[0] != 1.0:
        raise InputError(f"{where}den] must list 1 and then 1 to {MAX_POLES} coefficients "
                         f"(monic), not {den.size if den.ndim == 1 else den.shape} entries")
    if num.ndim != 1 or not 1 <= num.size < den.size:
        raise InputError(f"{where}num] must list 1 to {den.size - 1} coefficients (fewer zeros "
                         "than poles)")
    unit = params.matrices[pre + "den"].get("unit")
    if unit not in ("1", "", "-", parameters_unit(pre + "den_")):   # "1": older files
        raise InputError(f"{where}den] unit {unit!r}: the monic denominator's list is in no "
                         "one unit (its leading 1 dimensionless, each den_k in 1/s^k): "
                         f"'{parameters_unit(pre + 'den_')}'")
    if "x0" in mats and mats["x0"].shape != (den.size - 1,):
        raise InputError(f"{where}x0] must list {den.size - 1} entries, one per pole")
    delay = diag.get("delay_s", 0.0) or 0.0
    if not isinstance(delay, (int, float)) or not 0 <= delay <= MAX_DELAY_S:
        raise InputError(f"{path}: delay_s {delay!r} of {out}: a delay is 0 to {MAX_DELAY_S:g} s")
    check_repeated(path, [(pre + f"{key}_{i}", params.parameters[pre + f"{key}_{i}"].value,
                           pre + key, i, v[i]) for key, v in (("den", den), ("num", num))
                          for i in range(v.size) if pre + f"{key}_{i}" in params.parameters])
    for key, v in (("den", den), ("num", num)):
        extra = pre + f"{key}_{v.size}"
        if extra in params.parameters:
            raise InputError(f"{path}: [parameters.{extra}] is not in [matrices.{pre}{key}]: "
                             "the file's parameters are another model than its matrices (a "
                             "merge or a hand edit)")
    d = params.parameters.get(pre + "delay")
    if d is not None and not as_written(d.value, delay):
        raise InputError(f"{path}: [parameters.{pre}delay] = {d.value!r} s and the fit's "
                         f"delay_s = {delay!r} s disagree: the model simulates with delay_s "
                         "(correct one of them, or fit again)")
    for name, p in params.parameters.items():
        k = name[len(pre):]
        power = int(k[4:]) if k[:4] in ("den_", "num_") and k[4:].isdigit() else None
        if power is None or not name.startswith(pre):
            continue
        power += (den.size - num.size) if k.startswith("num_") else 0
        s_pow = "s" if power == 1 else f"s^{power}"
        if not p.unit.replace(")", "").endswith(s_pow):
            raise InputError(f"{path}: [parameters.{name}] unit '{p.unit}': a coefficient of "
                             f"s^-{power} is in " + ("1" if k.startswith("den_") else "[y]/[u]")
                             + f"/{s_pow}")
    return mats
