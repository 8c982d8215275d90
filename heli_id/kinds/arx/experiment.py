"""ARX identification (CE150 manual 3.11) → ARX polynomials, poles, validation, on any rig.

    y(k) + a1·y(k−1) + … + a_na·y(k−na)
        = b1·u(k−nk) + … + b_nb·u(k−nk−nb+1) + e(k)

per output (``--output``, repeatable: MIMO as one MISO model per output), with one or more
inputs (``--input``). Defaults that work on raw logs:

- ``--detrend auto``: the metadata ``<signal>_setpoint`` values when the log has them; else a
  log that starts at rest (the input constant until it first changes, the output settled
  there) keeps its step, and only that rest level is removed; else the record mean. Also
  ``prefix`` (the mean of the first ``--prefix`` s), ``mean``, ``setpoint``, ``none``. The
  operating point taken off is stored (``diagnostics.operating_point``, its units beside):
  the fit %, every validation record and ``simulate`` take y = ȳ + G(u − ū) about it on the
  raw signals, never a record's own mean.
- ``--decimate auto``: chapter 4's rule on the record itself (the Bode magnitude of a first
  ARX(2,2,1) estimate falls to 3 % of its peak at the Nyquist frequency ω_N: Ts = π/ω_N),
  at most n/60; ``diagnostics.decimation`` says what was chosen and why. A raw 50-100 Hz log
  oversamples a rig's mechanics, which drives an equation-error model to poles near z = 1
  and noise modes near the Nyquist frequency. The anti-alias filter is a zero-phase FIR whose
  ends are padded with the record's own end values (no invented end transient).
- Orders: ``--na``, ``--nb``, ``--nk`` take N or a range A:B. Every combination is fitted
  (loss, AIC, FPE in a table); the model is the one with the fewest parameters within one
  point of the best simulation fit on the estimation data (``--select simulation``; ``aic``
  takes the lowest AIC), among orders whose A(z) is stable. An order on the top of its range
  is warned about.
- ``--method ls`` (least squares) or ``iv`` (refined instrumental variables: consistent under
  output noise, where least squares is biased).
- Standard errors: s²·(ΦᵀΦ)⁻¹ (IV: its sandwich) when the estimation residuals are white;
  when they fail the whiteness test, the Newey-West sandwich over their correlation length
  (said in the notes; the white-noise ones kept as ``diagnostics.outputs.Y.stderr_white``).
- Validation: simulation (the model driven by the inputs from the record's start, its own
  past outputs fed back) and one-step prediction fit %, each labelled, on ``--validate FILE``
  (started by ``--validate-x0 data|estimate|zero``: :mod:`heli_id.kinds.arx.validation`),
  or on the last ``--holdout`` fraction of the record (simulated from the record's start, and
  scored there only when that part moves: at least 10 % of the record's spread), or else on
  the estimation record itself (and said). A simulation fit below 0 % is warned about with
  what to try.

Poles: discrete (roots of A) and continuous s = ln(z)/Ts (``diagnostics.poles_continuous``).
Given body-dynamics parameters (I_elev, B_elev, tau_g; the calibration for raw outputs) the
physical pendulum's poles, I·s² + B·s + τg·cos ψ̄ = 0 at the record's mean angle ψ̄, go on the
same pole map and the distance of the nearest ARX poles is reported (the manual's check).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, names
from heli_id.kinds.arx.estimator import (coefficient_parameters, decimation_auto, downsample,
                                         fit_arx, fit_arx_iv, order_table, parse_range,
                                         polynomial_matrices, static_gains)
from heli_id.kinds.arx.validation import X0_HELP as ARX_X0_HELP, X0_MODES as ARX_X0_MODES
from heli_id.kinds.validating import (check_columns, validate_options, validation_inputs,
                                      x0_mode)
from heli_id.solvers.residuals import residual_input_lag, residual_report
from heli_id.solvers.metrics import fit_percent
from heli_id.solvers.validation_records import carry_over_warnings
from heli_id.report.figures import (Figure, Series, Table, correlation_figures,
                                    pole_zero_figure)


class Prepared(NamedTuple):
    U: np.ndarray            # inputs minus their operating point (decimated)
    Y: np.ndarray            # outputs minus theirs
    Ts: float                # sample time after decimation [s]
    u0: np.ndarray           # operating point of the inputs
    y0: np.ndarray           # and of the outputs
    ymean: np.ndarray        # mean of the raw outputs
    detrend: str             # what was removed
    decimation: dict
    t0: float                # the record's first time [s]
    units: dict              # signal -> its unit

    def times(self) -> np.ndarray:
        """The decimated samples' times [s]."""
        return self.t0 + np.arange(self.Y.shape[0]) * self.Ts


def at_rest_start(U, Y, min_samples: int = 10) -> int | None:
    """The number of samples before the inputs first change, when there are at least
    ``min_samples`` of them (a single sample tells nothing of a rest level) and the outputs
    stay settled there (a log from rest); None otherwise."""
    ch = np.flatnonzero(np.any(np.abs(np.diff(U, axis=0)) > 1e-9 * (1 + np.abs(U).max()), axis=1))
    k = int(ch[0]) + 1 if ch.size else U.shape[0]
    if k < min_samples:
        return None
    step = np.median(np.abs(np.diff(Y, axis=0)), axis=0) if Y.shape[0] > 1 else 0
    return k if np.all(np.ptp(Y[:k], axis=0) <= 3 * step + 1e-12) else None


def operating_point(rec, t, U, Y, inputs, outputs, options):
    """(u0, y0, what was removed) by ``--detrend``."""
    mode = options["detrend"]
    if mode == "auto":
        if all(rec.has_meta(f"{u}_setpoint") for u in inputs):
            mode = "setpoint"
        else:
            k = at_rest_start(U, Y)
            if k is not None:
                return U[0], Y[:k].mean(axis=0), "rest level before the first input change"
            mode = "mean"
    if mode == "prefix":
        k = max(2, int(np.searchsorted(t, t[0] + options["prefix"])))
        if k >= t.size // 2:
            raise InputError(f"{rec.label}: --prefix {options['prefix']} s is half the record "
                             "or more")
        return U[:k].mean(axis=0), Y[:k].mean(axis=0), f"mean of the first {options['prefix']} s"
    if mode == "mean":
        return U.mean(axis=0), Y.mean(axis=0), "record mean"
    if mode == "setpoint":
        return (np.array([rec.meta_float(f"{u}_setpoint", hint="operating point") for u in inputs]),
                np.array([rec.meta_float(f"{y}_setpoint", Y[:, j].mean())
                          for j, y in enumerate(outputs)]), "metadata setpoints")
    return np.zeros(U.shape[1]), np.zeros(Y.shape[1]), "nothing"


def decimation(options) -> int | None:
    """``--decimate``: a whole factor q ≥ 1, or None for auto."""
    text = str(options["decimate"]).strip()
    if text == "auto":
        return None
    if not text.isdigit() or int(text) < 1:
        raise InputError(f"arx: --decimate {options['decimate']!r}: the decimation is a whole "
                         "number ≥ 1 (keep every q-th sample), or auto")
    return int(text)


def orders(options) -> list[list[int]]:
    """The order ranges of na, nb, nk (``--na``, ``--nb``, ``--nk``): nb from 1, an ARX
    model's input term (nb = 0 is a model of the output alone)."""
    return [parse_range(options["na"], "na"),
            parse_range(options["nb"], "nb", 1, ": an ARX model needs an input term"),
            parse_range(options["nk"], "nk")]


def check_options(options) -> None:
    """The options of an ARX fit, before any work: the orders, the decimation, the prefix."""
    orders(options)
    decimation(options)
    if not options["prefix"] > 0:
        raise InputError(f"arx: --prefix {options['prefix']:g} s: the settled prefix of "
                         "--detrend prefix is a positive length")


def to_model_rate(label: str, dt: float, Ts: float, n: int) -> int:
    """The whole factor that decimates a record of ``n`` samples every ``dt`` s to a model's
    sample time ``Ts`` [s] (1: a record at Ts, as ``heli-id simulate`` writes one); else one
    line."""
    q = int(round(Ts / dt))
    if q < 1 or abs(q * dt - Ts) > 1e-4 * Ts:
        raise InputError(f"{label}: sampled every {dt:g} s: the ARX model's sample time "
                         f"{Ts:g} s is not a whole multiple of it (an ARX model runs at its "
                         f"own Ts: give a record sampled every {Ts:g} s or a whole fraction)")
    if n // q < 20:
        raise InputError(f"{label}: {n} samples of {dt:g} s decimated to the ARX model's "
                         f"sample time {Ts:g} s (by {q}) leave {n // q}: too few to simulate "
                         "(at least 20)")
    return q


def prepare(rec, inputs, outputs, options, model=None) -> Prepared:
    """The record's signals about their operating point, decimated: by ``--detrend`` and
    ``--decimate`` (an estimation record), or (``model``: a fitted model's (Ts, u0, y0)) about
    the model's operating point, the estimation record's and not the record's own, decimated
    to the model's sample time Ts (a record to score may rest)."""
    t = rec.uniform_time(20, "an ARX fit", any_rate=True)
    U = np.column_stack([rec.signal(u) for u in inputs])
    for k, u in enumerate(inputs if model is None else ()):
        if np.ptp(U[:, k]) <= 1e-12 * max(1.0, float(np.max(np.abs(U[:, k])))):
            hint = (" (a step at the record's first sample: fit tf --x0 zero fits it from rest)"
                    if U[0, k] != 0 else "")
            raise InputError(f"{rec.label}: column '{u}' is constant: it excites nothing; give a "
                             f"window where the input moves{hint}")
    dt = float(t[1] - t[0])
    if model is not None and not all(rec.has(y) for y in outputs):
        Y = np.tile(np.asarray(model[2], float), (t.size, 1))     # inputs only: from rest
    else:
        Y = np.column_stack([rec.signal(y) for y in outputs])
    if model is not None:
        q = to_model_rate(rec.label, dt, model[0], t.size)
        u0, y0 = (np.asarray(v, float) for v in model[1:])
        how, info = "the estimation record's operating point", {
            "q": q, "rule": "to the model's sample time"}
    else:
        u0, y0, how = operating_point(rec, t, U, Y, inputs, outputs, options)
        if decimation(options) is None:
            q, info = decimation_auto(U[:, 0] - u0[0], Y[:, 0] - y0[0], dt)
        else:
            q = decimation(options)
            info = {"q": q, "rule": "given (--decimate)"}
        if t.size // q < 20:
            raise InputError(f"{rec.label}: --decimate {q} leaves {t.size // q} of its "
                             f"{t.size} samples: too few (at least 20)")
    Ud = np.column_stack([downsample(c, q) for c in (U - u0).T])
    Yd = np.column_stack([downsample(c, q) for c in (Y - y0).T])
    return Prepared(Ud, Yd, dt * q, u0, y0, Y.mean(axis=0), how, {**info, "Ts_s": dt * q},
                    float(t[0]), {c: rec.unit(c) for c in [*inputs, *outputs]})


def choose_order(rows, sims, out: str, select: str) -> tuple[dict, list[str]]:
    """Among the stable orders: the fewest parameters within one point of the best simulation
    fit (``simulation``) or the lowest AIC (``aic``); and what was said about it."""
    if not rows:
        raise FitError(f"arx: no order in the ranges could be fitted to {out}")
    stable = [r for r in rows if r["stable"]] or rows
    if select == "aic":
        best = min(stable, key=lambda r: r["aic"])
        how = f"the lowest AIC ({best['aic']:.1f})"
    else:
        top = max(sims[id(r)] for r in stable)
        best = min((r for r in stable if sims[id(r)] >= top - 1.0),
                   key=lambda r: (r["d"], -sims[id(r)]))
        how = (f"the fewest parameters within one point of the best simulation fit on the "
               f"estimation data ({sims[id(best)]:.1f} %, best {top:.1f} %)")
    notes = []
    if len(rows) > 1:
        notes.append(f"{out}: order na={best['na']}, nb={best['nb']}, nk={best['nk']} chosen by "
                     f"{how}; AIC prefers " + ("the same" if best is min(
                         stable, key=lambda r: r["aic"]) else
                         "na={na}, nb={nb}, nk={nk}".format(**min(stable,
                                                                  key=lambda r: r["aic"]))))
    if not any(r["stable"] for r in rows):
        notes.append(f"{out}: no order in the ranges has a stable A(z)")
    return best, notes


def robust_model(m):
    """The model with the stderr policy applied: the estimation residuals (one-step errors)
    tested for whiteness; when they fail, Newey-West errors (the white-noise ones kept)."""
    from heli_id.solvers.residuals import autocorrelation_test
    from heli_id.solvers.uncertainty import coloured_residual_errors

    white = autocorrelation_test(m.fit.residuals)["white"]
    fit, kind = coloured_residual_errors(m.fit, white, scores=m.scores)
    return replace(m, fit=fit), kind


def edge_warnings(out, best, ranges) -> list[str]:
    return [f"{out}: {k}={best[k]} is the top of the searched range {r[0]}:{r[-1]}: widen --{k}"
            for k, r in zip(("na", "nb", "nk"), ranges) if len(r) > 1 and best[k] == r[-1]]


def pole_warnings(out, sp, Ts, fsim, capped: bool = False) -> list[str]:
    w = []
    if np.any(sp.real >= 0):
        w.append(f"{out}: a pole on or right of the imaginary axis (s = "
                 f"{sp[np.argmax(sp.real)]:.3g}): an integrator or an unstable model")
    if np.any(np.abs(sp.imag) > 0.8 * np.pi / Ts):
        w.append(f"{out}: poles near the Nyquist frequency ({np.pi / Ts:.3g} rad/s): noise modes; "
                 + ("the automatic decimation stopped at its limit (60 samples left), so a "
                    "longer record, a smaller --na or fit tf" if capped else
                    "decimate more (--decimate)"))
    if fsim < 0:
        w.append(f"{out}: the model simulates the data poorly (fit {fsim:.1f} %): its poles "
                 "describe one-step prediction, not the system; try fit tf (output error), "
                 "--method iv, another --decimate, or another order range")
    return w


def pendulum_poles(upstream, out, ymean):
    """The body-dynamics pendulum's poles I·s² + B·s + τg·cos ψ̄ = 0 at the mean angle."""
    if out not in ("y_elev", "elev") or not all(k in upstream for k in ("I_elev", "B_elev",
                                                                          "tau_g")):
        return None
    if out == "y_elev":
        if not all(k in upstream for k in ("k_elev", "y_elev0")):
            return None
        psi = (ymean - upstream.value("y_elev0")) / upstream.value("k_elev")
    else:
        psi = ymean
    I, B, tg = (upstream.value(k) for k in ("I_elev", "B_elev", "tau_g"))
    return np.roots([I, B, tg * math.cos(psi)]).astype(complex)


def output_figures(out, inputs, rows, tv, yv, ysim, ypred, fsim, fpred, rr, sp, phys, vlabel,
                   unit: str = ""):
    figs = [Figure(f"validation_{out}", "t [s]", f"{out} [{unit or '1'}]",
                   [Series(tv, yv, "measured"),
                    Series(tv, ysim, f"simulation ({fsim:.1f} %)", "dashed"),
                    Series(tv, ypred, f"one-step prediction ({fpred:.1f} %)", "dashed")],
                   caption=f"{out} on the {vlabel}")]
    if len(rows) > 1:
        by_na = {}
        for r in rows:
            by_na.setdefault(r["na"], []).append(r["aic"])
        figs.append(Figure(f"order_{out}", "na [1]", "AIC (best over nb, nk) [1]",
                           [Series(sorted(by_na), [min(by_na[k]) for k in sorted(by_na)],
                                   "AIC", "line")], caption=f"order selection for {out}"))
    dt = float(np.median(np.diff(tv))) if len(tv) > 1 else None
    for f in correlation_figures(out, rr, inputs[0], dt):     # one-step residuals
        f.caption = f"{out}, one-step residuals: {f.caption}"
        figs.append(f)
    extra = [] if phys is None else [Series(phys.real, phys.imag,
                                            "body-dynamics pendulum poles", "poles", color="C3")]
    figs.append(pole_zero_figure(f"poles_{out}", sp, pole_label="ARX poles (s = ln z / Ts)",
                                 caption=f"{out}: continuous-time poles (×)", extra=extra))
    return figs


def order_rows_table(out, rows, sims) -> Table:
    return Table(f"order selection for {out} (estimation data)",
                 ["na", "nb", "nk", "parameters", "loss", "AIC", "FPE", "stable",
                  "simulation fit [%]"],
                 [[r["na"], r["nb"], r["nk"], r["d"], r["loss"], r["aic"], r["fpe"],
                   "yes" if r["stable"] else "no", sims.get(id(r), float("nan"))] for r in rows])


def scored(res, out, m, sp: "Split", j: int, prep: Prepared):
    """The model simulated and predicted on the split's record, about the estimation
    record's operating point, on the raw signals (y = ȳ + G(u − ū), as every consumer of
    the file simulates it) over the part scored: (t, measured, simulated, predicted, the
    first input, what it is scored on); a held-out part that hardly moves is said and the
    whole record scored, and a stretch where the measured output rests while the model
    moves it is warned about (:mod:`heli_id.solvers.rests`)."""
    from heli_id.solvers.rests import held_warning

    y0 = prep.y0[j]
    yv_all = sp.Yv[:, j]
    ysim_all, ypred_all = m.simulate(yv_all, sp.Uv), m.predict(yv_all, sp.Uv)
    score, scored_on = sp.score, sp.label
    yv = yv_all[score]
    if score != slice(None) and np.linalg.norm(yv - yv.mean()) < \
            0.1 * np.linalg.norm(yv_all - yv_all.mean()):
        res.warnings.append(f"{out}: the held-out part hardly moves (under 10 % of the "
                            "record's spread): its fit % would mean little, so the fit % is "
                            "the whole record's (estimation data included)")
        score, scored_on = slice(None), "whole record (the held-out part hardly moves)"
    tv, yv, ysim = prep.times()[score], y0 + yv_all[score], y0 + ysim_all[score]
    held = held_warning(tv, yv, ysim, prep.units[out])
    res.warnings.extend([f"{out}: {held}"] if held else [])
    return tv, yv, ysim, y0 + ypred_all[score], sp.Uv[score][:, 0], scored_on


class Split(NamedTuple):
    Ue: np.ndarray
    Ye: np.ndarray
    Uv: np.ndarray           # the record the model is simulated on, from its start
    Yv: np.ndarray
    score: slice             # the part of it the fit % is taken on
    label: str


class Arx(Experiment):
    name = "arx"
    rig_kind = None
    summary = "ARX polynomials with order selection, validation and poles"
    no_start = "an ARX model is linear in its coefficients: least squares needs no start"
    listing = 190                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "arx": ("heli-id fit arx {C}arx_prbs.csv --input u1 --output y_elev --validate "
                "{C}arx_prbs_validation.csv -o arx.toml",
                ()),
    }
    table_columns = ("t",)
    options = (
        Option("input", str, "u1", "input signal(s), comma separated (repeat --input on the "
               "command line)", repeatable=True),
        Option("output", str, "y_elev", "output signal(s), comma separated", repeatable=True),
        Option("na", str, "2:4", "order of A: N or a range A:B"),
        Option("nb", str, "1:3", "order of each B: N or a range A:B"),
        Option("nk", str, "1", "input delay in samples: N or a range A:B"),
        Option("detrend", str, "auto", "remove the operating point: auto (the rest level of a "
               "log from rest, else setpoints or the mean), prefix, mean, setpoint, none",
               choices=("auto", "prefix", "mean", "setpoint", "none")),
        Option("prefix", float, 2.0, "length of the settled prefix for --detrend prefix [s]"),
        Option("decimate", str, "auto", "keep every q-th sample after anti-alias filtering: "
               "a factor, or auto (chapter 4's rule on the record)"),
        Option("method", str, "ls", "least squares, or refined instrumental variables",
               choices=("ls", "iv")),
        Option("select", str, "simulation", "order choice: fewest parameters within one point "
               "of the best simulation fit, or the lowest AIC", choices=("simulation", "aic")),
        Option("holdout", float, 0.0, "fraction at the end held out for validation when no "
               "--validate file is given (0: validate on the estimation record, and say so)"),
    ) + validate_options("simulation fit % of the model on it", modes=ARX_X0_MODES,
                         x0_help=ARX_X0_HELP)

    def uses(self, options):
        return ("I_elev", "B_elev", "tau_g", "k_elev", "y_elev0")

    def check_record(self, record, options):
        check_columns(record, self.name, options)
        check_options(options)

    def gives(self, options):
        return ()

    def _split(self, prep: Prepared, inputs, outputs, options) -> Split:
        h = options["holdout"]
        if h == 0:
            return Split(prep.U, prep.Y, prep.U, prep.Y, slice(None),
                         "estimation record" + ("" if options.get("validate") else
                                                " (no validation data: give --validate FILE "
                                                "or --holdout F)"))
        if not 0 < h < 0.9:
            raise InputError(f"arx: --holdout {h} must be between 0 and 0.9")
        cut = int(round((1 - h) * prep.U.shape[0]))
        return Split(prep.U[:cut], prep.Y[:cut], prep.U, prep.Y, slice(cut, None),
                     f"held-out last {100 * h:.0f} % of the record (simulated from its start)")

    def _fit(self, records, upstream, options, init):
        inputs, outputs = names(options["input"]), names(options["output"])
        if not inputs or not outputs:
            raise InputError("arx: give at least one --input and one --output")
        if len(records) != 1:
            raise InputError(f"arx: give one estimation record (got {len(records)}); use "
                             "--validate for a second one")
        prep = prepare(records[0], inputs, outputs, options)
        sp = self._split(prep, inputs, outputs, options)
        ranges = orders(options)
        res = ExperimentResult(experiment=self.name, parameters={}, diagnostics={
            "Ts": prep.Ts, "decimation": prep.decimation,
            "detrend": prep.detrend, "method": options["method"],
            "operating_point": {**{u: float(v) for u, v in zip(inputs, prep.u0)},
                                **{y: float(v) for y, v in zip(outputs, prep.y0)}},
            "operating_point_units": {c: prep.units[c] or "1" for c in [*inputs, *outputs]}})
        per_output, models = {}, {}
        for j, out in enumerate(outputs):
            per_output[out], models[out] = self._one_output(res, out, inputs, sp, j, ranges,
                                                            prep, upstream, options)
        first = per_output[outputs[0]]
        res.diagnostics.update({"outputs": per_output,
                                "fit_percent": first["fit_percent_simulation"],
                                "fit_percent_kind": f"simulation on the {first['fit_percent_on']}",
                                "poles_continuous": first["poles_continuous"]})
        for k in ("pole_distance_relative", "pendulum_poles"):
            if k in first:
                res.diagnostics[k] = first[k]
        lags = {o: d["residual_input_lag_s"] for o, d in per_output.items()
                if "residual_input_lag_s" in d}
        if lags:
            res.diagnostics["residual_input_lag_s"] = lags
        res.warnings.extend(w for w in [records[0].time_hint()] if w)
        vrecs = validation_inputs(options)
        if vrecs:
            checked = [self._validate(res, models, v, inputs, outputs, prep, options)
                       for v in vrecs]
            res.diagnostics["validation"] = [r.to_json() for r in checked]
            res.warnings.extend(carry_over_warnings(
                {o: d["fit_percent_simulation"] for o, d in per_output.items()}, checked))
        res.upstream_used.update(self.upstream_used(upstream, options))
        return res

    def _validate(self, res, models, vrec, inputs, outputs, prep, options):
        """The models simulated on a validation record (about the estimation record's
        operating point, decimated to the model's sample time), started by --validate-x0
        (:mod:`heli_id.kinds.arx.validation`): the record's ValidationRecord, its figures
        into ``res``."""
        from heli_id.kinds.arx.validation import arx_validation, check_x0

        mode = check_x0(x0_mode(options, own="data"), "--validate-x0", "arx")
        rec, figs = arx_validation(
            vrec, prepare(vrec, inputs, outputs, options, model=(prep.Ts, prep.u0, prep.y0)),
            {o: models[o].A for o in outputs},
            {o: [models[o].B(k) for k in range(len(inputs))] for o in outputs}, outputs,
            prep.Ts, mode)
        res.figures.extend(figs)
        return rec

    def _estimate(self, out, inputs, sp: Split, j, ranges, prep, options):
        """The order table, every stable candidate's simulation fit, the chosen model."""
        ye = sp.Ye[:, j]
        rows = order_table(ye, sp.Ue, *ranges, inputs)
        sims = {}
        for r in rows:
            if r["stable"] or not any(x["stable"] for x in rows):
                m = fit_arx(ye, sp.Ue, out, inputs, r["na"], [r["nb"]] * len(inputs),
                            [r["nk"]] * len(inputs), prep.Ts)
                sims[id(r)] = fit_percent(ye, m.simulate(ye, sp.Ue))
        best, notes = choose_order(rows, sims, out, options["select"])
        fitter = fit_arx_iv if options["method"] == "iv" else fit_arx
        m = fitter(ye, sp.Ue, out, inputs, best["na"], [best["nb"]] * len(inputs),
                   [best["nk"]] * len(inputs), prep.Ts)
        return rows, sims, best, notes, m

    def _one_output(self, res, out, inputs, sp: Split, j, ranges, prep, upstream, options):
        """Order selection, the fit, validation, poles: numbers into ``res``, then figures."""
        rows, sims, best, notes, m = self._estimate(out, inputs, sp, j, ranges, prep, options)
        m, kind = robust_model(m)
        res.notes.extend(notes + ([f"{out}: standard errors are {kind['stderr_kind']}; the "
                                   "white-noise ones are in the diagnostics (stderr_white)"]
                                  if "stderr_white" in kind else []))
        res.warnings.extend(edge_warnings(out, best, ranges))
        if not m.fit.identifiability.identifiable:
            res.warnings.extend(f"{out}: {w}" for w in m.fit.identifiability.warnings)
        res.parameters.update(coefficient_parameters(m, prep.units, self.name))
        res.matrices.update(polynomial_matrices(m, prep.units))
        tv, yv, ysim, ypred, uv, scored_on = scored(res, out, m, sp, j, prep)
        fsim, fpred = fit_percent(yv, ysim), fit_percent(yv, ypred)
        na = best["na"]
        rr = residual_report((yv - ypred)[na:], uv[na:])
        res.warnings.extend(f"{out}: {w}" for w in rr["warnings"])
        zp, spc = m.poles(), m.poles_continuous()
        res.warnings.extend(pole_warnings(out, spc, prep.Ts, fsim,
                                          bool(prep.decimation.get("capped"))))
        gains, gain_warns = static_gains(m, out, inputs, prep.units)
        res.warnings.extend(gain_warns)
        d = {"na": na, "nb": best["nb"], "nk": best["nk"], "fit_percent_simulation": fsim,
             "fit_percent_prediction": fpred, "fit_percent_on": scored_on,
             "static_gain": gains,
             "poles_discrete": [[float(z.real), float(z.imag)] for z in zp],
             "poles_continuous": [[float(s.real), float(s.imag)] for s in spc],
             "whiteness_p": rr["autocorrelation"]["p_value"],
             "input_residual_p": rr["cross_correlation"]["p_value"],
             "residuals_white": rr["autocorrelation"]["white"], **kind}
        phys = pendulum_poles(upstream, out, prep.ymean[j])
        if phys is not None:
            dist = [float(np.min(np.abs(spc - p))) for p in phys]
            rel = [dd / abs(p) for dd, p in zip(dist, phys)]
            d.update({"pendulum_poles": [[float(p.real), float(p.imag)] for p in phys],
                      "pole_distance": dist, "pole_distance_relative": rel})
            res.notes.append(f"{out}: the ARX poles nearest the body-dynamics pendulum lie "
                             f"{100 * max(rel):.1f} % of |s| away")
        lag = residual_input_lag((yv - ypred)[na:], uv[na:], best["nk"] + best["nb"] - 2)
        if lag is not None:
            d["residual_input_lag_s"] = lag[0] * prep.Ts
            res.warnings.append(f"{out}: the one-step residuals correlate most with {inputs[0]} "
                                f"{lag[0] * prep.Ts:.4g} s earlier (r = {lag[1]:+.2f}, 99 % "
                                f"band of the largest lag ±{lag[2]:.2f}), beyond the model's input lags "
                                f"({best['nk']}…{best['nk'] + best['nb'] - 1} samples of "
                                f"{prep.Ts:.4g} s): a dead time it lacks? raise --nk (or give "
                                "a range, --nk A:B)")
        res.tables.append(order_rows_table(out, rows, sims))
        res.figures.extend(output_figures(out, inputs, rows, tv, yv, ysim, ypred, fsim, fpred,
                                          rr, spc, phys, sp.label, prep.units[out]))
        res.deferred.append(lambda out=out, j=j, m=m: bode_of_arx(out, inputs, sp, j, m, prep.Ts))
        return d, m


def bode_of_arx(out, inputs, sp, j, m, Ts):
    """Each input's model Bode over the data's frequency response (a report's figures)."""
    from heli_id.kinds.bode import arx_bode

    return [f for k, u in enumerate(inputs)
            for f in arx_bode(f"arx_{out}_{u}", sp.Ue[:, k], sp.Ye[:, j], m.A, m.B(k), Ts,
                              title=f"{out}/{u}")]


def stored_arx(path: str, params, out: str, inputs: list[str]):
    """One output's A and B_j of a fit arx file, through the kind's schema: A monic, each a
    list of at most MAX_ORDER + 1 coefficients; one line else."""
    from heli_id.kinds.arx.estimator import MAX_ORDER
    from heli_id.kinds.base import check_repeated

    try:
        A = np.asarray(params.matrices[f"arx_A_{out}"]["value"], float)
        Bs = [np.asarray(params.matrices[f"arx_B_{out}_{u}"]["value"], float) for u in inputs]
    except KeyError:
        raise InputError(f"{path}: no ARX polynomials of {out}") from None
    for name, v in [(f"arx_A_{out}", A)] + [(f"arx_B_{out}_{u}", b) for u, b in zip(inputs, Bs)]:
        if v.ndim != 1 or not 1 <= v.size <= 2 * MAX_ORDER + 1:
            raise InputError(f"{path}: [matrices.{name}] must list 1 to {2 * MAX_ORDER + 1} "
                             f"coefficients, not {list(v.shape)}")
    if A[0] != 1.0:
        raise InputError(f"{path}: [matrices.arx_A_{out}] starts with {float(A[0]):g}: A(z) is "
                         "monic (1 first)")
    P = params.parameters
    pairs = [(f"arx_{out}_a{i}", A[i], f"arx_A_{out}", i) for i in range(1, A.size)]
    for u, b in zip(inputs, Bs):        # b1 … b_nb: B's last nb entries (nk zeros lead)
        nb = sum(f"arx_{out}_b{i}_{u}" in P for i in range(1, b.size + 1))
        pairs += [(f"arx_{out}_b{i}_{u}", b[b.size - nb + i - 1], f"arx_B_{out}_{u}",
                   b.size - nb + i - 1) for i in range(1, nb + 1)]
    check_repeated(path, [(n, P[n].value, m, k, v) for n, v, m, k in pairs if n in P])
    units = [(f"matrices.arx_A_{out}", params.matrices[f"arx_A_{out}"].get("unit"))] + [
        (f"parameters.{k}", p.unit) for k, p in params.parameters.items()
        if k.startswith(f"arx_{out}_a") and k[len(f"arx_{out}_a"):].isdigit()]
    for where, unit in units:
        if unit not in ("1", "", "-"):
            raise InputError(f"{path}: [{where}] unit {unit!r}: A(z)'s coefficients are "
                             "dimensionless (1)")
    return A, Bs
