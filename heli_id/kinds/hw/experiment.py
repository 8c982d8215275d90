"""Hammerstein–Wiener models by output error (``heli-id fit hw``, MATLAB ``nlhw``), on any
rig's logs: the propeller rigs' motor dead band at the input and mechanical stops at the
output around linear dynamics.

    w_i = f_i(u_i),   z = Σ_i B_i/A·e^(−sτ) w_i,   y = g(z) [+ d]

``--input-nonlinearity`` (once for every input, or once per input, in order) and
``--output-nonlinearity``: ``deadzone`` (thresholds ``lower``, ``upper``, the lower side's
slope), ``saturation`` (stops ``lower``, ``upper``), ``pwlinear:K``, ``poly:D``, ``none``
(:mod:`heli_id.kinds.hw.maps`, which states the normalisation: every map passes its signal
with unit slope, the linear block carries the static gain). The linear block: a continuous
transfer function with exact ZOH (``--time continuous``, default; ``--poles N --zeros M``,
``--delay S|estimate`` shared by the inputs) or a discrete polynomial (``--time discrete``).
``--x0 zero`` (default: a model that carries the dead band starts from rest) or
``estimate`` (the linear block's initial state per record). Several records are fitted
jointly (:mod:`heli_id.kinds.hw.estimator`: exact sensitivities, LM, the linear ``fit tf``
start and a deterministic multi-start over the thresholds from the data's quantiles).

Reported: every map's and the linear block's parameters with standard errors (Newey–West when
the residuals are coloured), ``diagnostics.fit_percent`` (simulation, all records together;
``fit_percent_per_record``), the poles and zeros, how many samples lie beyond each threshold
(a threshold the data never cross is not identifiable, and the identifiability analysis says
so), the validation records of ``--validate``. The report draws the maps with their 95 %
bands, the linear block's Bode, the data with the fit per record.
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec, \
    fit_diagnostics, names
from heli_id.kinds.validating import (check_columns, check_delay, record_figure,
                                                    validate_options, validation_inputs, x0_mode)
from heli_id.kinds.hw import estimator as E
from heli_id.kinds.hw import maps
from heli_id.kinds.hw.model import HWModel, parameter_units
from heli_id.kinds.tf.experiment import MAX_POLES

NORMALISATION = ("normalisation: every static map passes its signal with unit slope (the dead "
                 "zone's upper slope, the saturation's middle, the piecewise-linear map's mean "
                 "slope over its outer breaks are 1; the polynomial's mean slope from 0 to "
                 "the data's extreme is 1); the linear block carries the static gain")


def names_of(options, key) -> list[str]:
    return names(options.get(key))


def map_kinds(options, inputs) -> tuple[list[tuple[str, int]], tuple[str, int]]:
    """Each input's map kind and the output's, refused in one line when malformed."""
    given = names_of(options, "input_nonlinearity") or ["deadzone"]
    if len(given) not in (1, len(inputs)):
        raise InputError(f"hw: {len(given)} --input-nonlinearity for {len(inputs)} inputs: "
                         "give one for all, or one per input in order")
    try:
        ins = [maps.parse(g, "--input-nonlinearity") for g in
               (given * len(inputs) if len(given) == 1 else given)]
        out = maps.parse(options.get("output_nonlinearity") or "saturation",
                         "--output-nonlinearity")
    except ValueError as e:
        raise InputError(f"hw: {e}") from None
    return ins, out


class HammersteinWiener(Experiment):
    name = "hw"
    rig_kind = None
    summary = "Hammerstein-Wiener model by output error: dead band, stops (as MATLAB nlhw)"
    uses_init = True
    listing = 260
    examples = {
        "hw": ("heli-id fit hw {C}motor_static.csv --input u1 --output y_elev --poles 2 "
               "--zeros 0 --input-nonlinearity deadzone --output-nonlinearity none --t-end 300 "
               "-o hw.toml", ()),
        "hw validate": ("heli-id validate hw.toml {C}motor_static.csv --t-start 300 "
                        "--x0 estimate", ("hw",)),
    }
    model_kind = "hw"
    options = (
        Option("input", str, "u1", "input signal(s) (columns of the log; repeat --input): "
               "each with its own input map", repeatable=True),
        Option("output", str, "y_elev", "output signal (a column of the log)", repeatable=True),
        Option("poles", int, 2, f"number of poles N of the linear block (1 to {MAX_POLES})",
               bounds=(1, MAX_POLES)),
        Option("zeros", int, 1, "number of zeros M of the linear block (M < N in continuous "
               "time)", bounds=(0, MAX_POLES - 1)),
        Option("input_nonlinearity", str, "deadzone", "input map(s): deadzone, saturation, "
               "pwlinear:K, poly:D or none (once for all inputs, or once per input)",
               repeatable=True),
        Option("output_nonlinearity", str, "saturation", "output map: saturation, deadzone, "
               "pwlinear:K, poly:D or none"),
        Option("delay", str, "0", "input delay [s] shared by the inputs, or 'estimate'"),
        Option("x0", str, "zero", "initial state of the linear block: zero (at rest) or "
               "estimate (per record)", choices=("zero", "estimate")),
        Option("time", str, "continuous", "linear block: continuous (exact ZOH) or discrete",
               choices=("continuous", "discrete")),
        Option("offset", str, "auto", "constant output offset after the output map: "
               "estimate, none, or auto (none when every record starts at rest at 0)",
               choices=("auto", "estimate", "none")),
    ) + validate_options()

    def gives(self, options):
        opts = {**{o.name: o.default for o in self.options}, **dict(options or {})}
        ins, outs = names_of(opts, "input"), names_of(opts, "output")
        try:
            s = self._structure(opts, ins, outs[:1] or ["y"], 0.02, [np.zeros((3, len(ins)))],
                                [np.zeros(3)])
        except InputError:
            return ()
        return tuple(ParamSpec(n, u, "") for n, u in parameter_units(s, {}).items())

    def check_record(self, record, options):
        check_columns(record, self.name, options)

    def _structure(self, options, ins, outs, T, Us, ys) -> E.Structure:
        N, M, time = int(options["poles"]), int(options["zeros"]), options["time"]
        if N < 1 or M < 0 or (M >= N and time == "continuous"):
            raise InputError(f"hw: --poles {N} --zeros {M}: need N ≥ 1 and 0 ≤ M < N (a "
                             "strictly proper continuous block)")
        if len(outs) != 1:
            raise InputError(f"hw: --output {','.join(outs)}: a hw model has one output (fit "
                             "each output on its own)")
        kin, kout = map_kinds(options, ins)
        U, y = np.vstack(Us), np.concatenate(ys)
        in_maps = tuple(maps.spec_for(k, o, U[:, i]) for i, (k, o) in enumerate(kin))
        delay = str(options["delay"])
        offset = options["offset"] == "estimate" or options["offset"] == "auto" and not all(
            yy[0] == 0 and not np.any(uu[0]) for uu, yy in zip(Us, ys))
        return E.Structure(tuple(ins), outs[0], in_maps, maps.spec_for(*kout, y), time, N, M,
                           float(T), x0=options["x0"], offset=bool(offset),
                           delay_free=delay == "estimate" and time == "continuous")

    def _delay(self, options):
        d = str(options["delay"])
        if d == "estimate":
            return d
        try:
            v = float(d)
            if not v >= 0 or not np.isfinite(v):
                raise ValueError
        except ValueError:
            raise InputError(f"hw: --delay {d!r}: give a delay in seconds (≥ 0) or "
                             "'estimate'") from None
        return v

    def _data(self, records, ins, out):
        data, ts, T = [], [], None
        for rec in records:
            t = rec.uniform_time(40, "a Hammerstein-Wiener fit", any_rate=True)
            Tr = float(np.median(np.diff(t)))
            if T is not None and abs(Tr - T) > 1e-6 * T:
                raise InputError(f"{rec.label}: sample time {Tr:g} s differs from the first "
                                 f"record's {T:g} s")
            T = T or Tr
            data.append(E.Data(np.column_stack([rec.signal(u) for u in ins]), rec.signal(out),
                               rec.label))
            ts.append(t)
        return data, ts, T

    def _fit(self, records, upstream, options, init):
        ins, outs = names_of(options, "input"), names_of(options, "output")
        delay = self._delay(options)
        if delay != "estimate":
            check_delay("hw", delay, records, inputs=ins)
        data, ts, T = self._data(records, ins, outs[0])
        s = self._structure(options, ins, outs, T, [d.U for d in data], [d.y for d in data])
        units = {u: records[0].unit(u) for u in ins + outs}
        punits = parameter_units(s, units)
        names = s.names(len(data))
        try:
            f = E.fit_hw(s, data, delay=delay, init=init,
                         units=[punits.get(n, units[s.output]) for n in names])
        except (ValueError, np.linalg.LinAlgError) as e:
            raise FitError(f"hw: {e}") from None
        return self._result(s, f, data, ts, units, options, records)

    def _result(self, s, f, data, ts, units, options, records):
        from heli_id.solvers.residuals import Trace, check_simulation, fit_percent
        from heli_id.solvers.uncertainty import coloured_residual_errors

        traces = [Trace(t, d.y, yh, d.U[:, 0], d.label) for t, d, yh in zip(ts, data, f.yhat)]
        check = check_simulation(traces, unit=units[s.output])
        fit, kind = coloured_residual_errors(f.fit, check.tests["autocorrelation"]["white"],
                                             segments=[d.y.size for d in data])
        model = build_model(s, f, fit, units, options)
        y_all, yh_all = np.concatenate([d.y for d in data]), np.concatenate(f.yhat)
        res = ExperimentResult(experiment=self.name, parameters=dict(model.parameters),
                               matrices=model.matrices())
        res.diagnostics.update({**fit_diagnostics(fit), **kind, **check.diagnostics(),
                                "fit_percent": float(fit_percent(y_all, yh_all)),
                                "rmse_outputs": {s.output: float(np.sqrt(np.mean(
                                    (y_all - yh_all) ** 2)))},
                                "rmse_unit": {s.output: units[s.output]},
                                "fit_percent_per_record": [float(v) for v in check.fit_percent],
                                "fit_percent_kind": "simulation", "x0": s.x0,
                                "poles": [[float(p.real), float(p.imag)] for p in model.poles],
                                "zeros": {u: [[float(z.real), float(z.imag)] for z in zz]
                                          for u, zz in zip(s.inputs, model.zeros)},
                                "search": f.search, "normalisation": NORMALISATION,
                                "beyond_thresholds": beyond_thresholds(s, f, data),
                                "hw": model.structure_doc()})
        if s.time == "continuous":
            res.diagnostics["poles_continuous"] = res.diagnostics["poles"]
        res.warnings.extend(identifiability_warnings(s, fit) + check.warnings)
        res.notes.extend(fit_notes(s, model, res.diagnostics, kind))
        res.figures.extend(figures(s, model, fit, traces, check, data, units))
        self._validation(res, model, options)
        return res

    def _validation(self, res, model, options):
        from heli_id.solvers.validation_records import carry_over_warnings

        vrecs = validation_inputs(options)
        if not vrecs:
            return
        mode = x0_mode(options)
        pairs = model.validation_traces(vrecs, None, mode)
        recs = [r for r, _ in pairs]
        res.diagnostics["validation"] = [r.to_json() for r in recs]
        res.diagnostics["validation_fit_percent"] = recs[0].fit_percent
        res.warnings.extend(carry_over_warnings(res.diagnostics["fit_percent"], recs))
        o = model.structure.output
        res.figures.extend(record_figure(o, r, t, y, yh, o, model.units.get(o, "1"))
                           for r, (t, y, yh) in pairs)


def build_model(s, f, fit, units, options) -> HWModel:
    """The typed model of a fit: θ without the initial states, their matrix, the parameters
    with the published standard errors."""
    from heli_id.io.params import Parameter

    sl = s.slices(len(f.yhat))
    p = sl["size"] - (s.N * len(f.yhat) if s.x0 == "estimate" else 0)
    x0 = np.array([f.theta[sl[("x0", r)]] for r in range(len(f.yhat))]) if s.x0 == "estimate" \
        else np.zeros((0, s.N))
    params = {n: Parameter(float(fit.values[k]), fit.units[k], float(fit.stderr[k]), "hw")
              for k, n in enumerate(fit.names[:p])}
    return HWModel(structure=s, theta=np.asarray(f.theta[:p], float), delay=f.delay, x0=x0,
                   units=dict(units), parameters=params,
                   options={k: v for k, v in options.items() if v is not None
                            and k not in ("validate",)})


def beyond_thresholds(s, f, data) -> dict[str, int]:
    """Samples of the fit beyond each threshold or limit (a threshold the data never cross is
    not identifiable): the input maps' on the inputs, the output map's on z."""
    out = {}
    sl = s.slices(len(data))
    for i, (u, m) in enumerate(zip(s.inputs, s.in_maps)):
        if m.kind in ("deadzone", "saturation"):
            lo, up = f.theta[sl[("in", i)]][:2]
            x = np.concatenate([d.U[:, i] for d in data])
            out[f"{u}_lower"], out[f"{u}_upper"] = int(np.sum(x < lo)), int(np.sum(x > up))
    if s.out_map.kind in ("deadzone", "saturation"):
        lo, up = f.theta[sl["out"]][:2]
        d = float(f.theta[sl["offset"]][0]) if s.offset else 0.0
        y = np.concatenate(f.yhat) - d
        tol = 1e-12 * (np.ptp(y) or 1.0)
        if s.out_map.kind == "saturation":
            out[f"{s.output}_lower"] = int(np.sum(np.abs(y - lo) <= tol))
            out[f"{s.output}_upper"] = int(np.sum(np.abs(y - up) <= tol))
    return out


def identifiability_warnings(s, fit) -> list[str]:
    """The identifiability analysis' warnings, and a dead zone whose thresholds crossed."""
    out = list(fit.identifiability.warnings)
    out += [f"{n} ended at its bound (a threshold or stop within its signal's range "
            "widened by its span, a dead zone's slope ≥ 0): the data do not place it; try "
            "another map or --init" for n in fit.at_bound if n != "delay"] + (["the delay ended at 0: the record shows none; fit with "
                                 "--delay 0"] if "delay" in fit.at_bound else [])
    for u, m in zip(s.inputs, s.in_maps):
        if m.kind in ("deadzone", "saturation"):
            lo, up = fit[f"{u}_lower"], fit[f"{u}_upper"]
            seen = np.isfinite(fit.se(f"{u}_lower")) and np.isfinite(fit.se(f"{u}_upper"))
            if lo > up and seen:
                out.append(f"{u}: the {m.kind}'s lower threshold {lo:.4g} lies above its upper "
                           f"{up:.4g}: the map has no band; try --input-nonlinearity none or "
                           "poly:3")
    return out


def fit_notes(s, model, diag, kind) -> list[str]:
    sr = diag["search"]
    maps_said = ", ".join(f"{u}: {m.label}" for u, m in zip(s.inputs, s.in_maps))
    notes = [f"{s.output}: input maps {maps_said}; output map {s.out_map.label}; a "
             f"{s.time} linear block with {s.N} poles and {s.M} zeros; fit "
             f"{diag['fit_percent']:.2f} % (simulation, x0 {s.x0}); {sr['candidates']} "
             f"multi-start candidates, {sr['local_searches']} local searches, best from "
             f"{sr['best_start']}", NORMALISATION]
    if "stderr_white" in kind:
        notes.append(f"standard errors are {kind['stderr_kind']}; the white-noise ones are in "
                     "the diagnostics (stderr_white)")
    beyond = diag["beyond_thresholds"]
    if beyond:
        notes.append("samples beyond each threshold or at each stop: " + ", ".join(
            f"{k} {v}" for k, v in beyond.items()))
    return notes


def figures(s, model, fit, traces, check, data, units) -> list:
    from heli_id.report.figures import simulation_figures

    out = simulation_figures(s.output, traces, check, s.output,
                             units.get(s.output, "1"), s.inputs[0])
    out.extend(map_figures(s, model, fit, data, units))
    out.extend(bode_of_block(s, model, units))
    return out


def map_figures(s, model, fit, data, units) -> list:
    """Each static map over its data's range with its 95 % band (delta method)."""
    from heli_id.report.figures import Figure, Series

    sl = s.slices(len(data))
    figs = []
    yu = units.get(s.output, "1")
    z = np.concatenate([E.simulate(E.Structure(**{**s.__dict__, "offset": False,
                                                  "out_map": maps.MapSpec("none")}),
                                   _no_out(s, fit.values, sl), d, k, len(data), model.delay)
                        for k, d in enumerate(data)])
    spans = [(f"{u}", m, sl[("in", i)], np.concatenate([d.U[:, i] for d in data]),
              units.get(u, "1")) for i, (u, m) in enumerate(zip(s.inputs, s.in_maps))]
    spans.append((f"{s.output} (output map of z)", s.out_map, sl["out"], z, yu))
    for label, m, cols, x, xu in spans:
        if m.kind == "none":
            continue
        lo, hi = float(np.min(x)), float(np.max(x))
        pad = 0.1 * (hi - lo or 1.0)
        g = np.linspace(lo - pad, hi + pad, 400)
        p = fit.values[cols]
        f = maps.evaluate(m, g, p, False)
        b = maps.band(m, g, p, fit.covariance[cols, cols])
        key = label.split(" ")[0]
        figs.append(Figure(f"map_{key}", f"{key} [{xu}]", f"map output [{xu}]",
                           [Series(g, f, f"{m.label}", color="C0"),
                            Series(g, f + b, "95 % band", "dashed", color="C7"),
                            Series(g, f - b, "", "dashed", color="C7"),
                            Series(g, g, "identity", "dashed", color="C3")],
                           caption=f"the static map of {label}: {m.label} with its 95 % band "
                                   "(none drawn where a parameter is not identifiable)"))
    return figs


def _no_out(s, theta, sl):
    th = np.array(theta, float)
    keep = np.ones(th.size, bool)
    keep[sl["out"]] = False
    keep[sl["offset"]] = False
    return th[keep]


def bode_of_block(s, model, units) -> list:
    from heli_id.kinds.bode import gain_unit
    from heli_id.report.figures import bode_figures

    f = np.geomspace(1e-3 / s.T, 0.5 / s.T, 300)
    G = model.freqresp(2 * np.pi * f)
    out = []
    for i, u in enumerate(s.inputs):
        out.extend(bode_figures(f"{s.output}_{u}", [], [], [], [("linear block", f, G[i])],
                                title=f"{s.output}/{u}: the linear block",
                                unit=gain_unit(units.get(s.output, "1"), units.get(u, "1"))))
    return out
