"""State-space models of any rig's logs (``heli-id fit ss``), as MATLAB ``n4sid``/``ssest``.

    ẋ = A x + B (u − u0),   y = C x + D (u − u0) + y0

(``--time continuous``, the default) with the input held between samples (exact ZOH at the data's Ts), or x(k+1) = A x + B u at
Ts (``--time discrete``). Several ``--input`` and ``--output`` give one MIMO model; several
records are fitted jointly, each with its own initial state. Steps:

1. a subspace start (PO-MOESP) for every order of ``--order N|A:B``; the singular values of
   the subspace tell how many states the data show;
2. each start refined by output error (``--criterion oe``: the simulation error) or by
   prediction error with an innovations gain K (``pem``); with a range, the order of the
   lowest BIC is kept (the table lists every order's start and refined fit);
3. the chosen model brought to the block-diagonal canonical form, where its parameters are
   identifiable: a real pole, or a pair's s² + a1·s + a0 (poles with errors by the delta
   method), B, the free entries of C, K, x0 with standard errors
   s²(JᵀJ)⁻¹; static gains by the delta method.

Several outputs (``--structure auto``, :mod:`heli_id.kinds.ss.structure`): each output's own
modes first, then the coupled form from that model (or from the subspace start where that
costs less), kept where a mode shows in a second output on the whole record and on each of
its halves. A record of more than 30 000 samples chooses order and structure on its first
10 000 and polishes the model on all of it.

Operating point (``--offset auto``): a log that starts at rest at 0 (every input and output
exactly 0 at the first sample) is used as is; otherwise the inputs' mean over the records is
the operating point u0 and a constant output offset y0 is estimated. ``--x0 estimate``
(default) or ``zero``. ``--delay U=SECONDS`` (repeatable) shifts an input by whole samples;
``--delay estimate`` picks each input's delay (0 … 0.5 s) by the subspace start's fit.
``--feedthrough`` estimates D (default D = 0: no rig responds within the sample).
``--stable`` (default): every real pole and every pair's real part held ≤ 0 (continuous;
integrators allowed), as ``ssest`` does for simulation; ``--no-stable`` frees them.

Reported: the parameter file's ``[matrices.A]`` … ``[matrices.x0]`` in the canonical form
with their standard errors, poles and static gains (``diagnostics.poles_continuous``,
``poles_stderr``, ``static_gain``), the fit % per output (simulation), the residual tests,
the singular values and, under every input-output pair, the model's Bode plot over the
data's frequency response (spa) with its band. ``--validate FILE``: the fit % on another
record, its initial state estimated (``--validate-x0``).
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.kinds.validating import (check_columns, check_delay, validate_options,
                                      window_names, window_of, x0_mode)
from heli_id.experiments.base import Experiment, ExperimentResult, Option, names
from heli_id.solvers.validation_records import carry_over_warnings, validation_record
from heli_id.solvers.residuals import Trace, output_residuals
from heli_id.io.params import Parameter
from heli_id.report.figures import Figure, Series, Table, bode_figures, simulation_figures

MAX_DELAY_S = 0.5


def _names(value) -> list[str]:
    return names(value)


def parse_order(text: str) -> list[int]:
    try:
        if ":" in str(text):
            a, b = (int(v) for v in str(text).split(":"))
        else:
            a = b = int(text)
    except ValueError:
        raise InputError(f"ss: --order {text!r}: give N or a range A:B (e.g. 4:6)") from None
    if a < 1 or b < a or b > 20:
        raise InputError(f"ss: --order {text}: need 1 ≤ A ≤ B ≤ 20")
    return list(range(a, b + 1))


def parse_delays(text, inputs: list[str]) -> dict[str, float | str]:
    """``u1=0.1,u2=estimate`` or ``estimate`` (every input) → {input: seconds | 'estimate'}."""
    out: dict[str, float | str] = {u: 0.0 for u in inputs}
    for item in _names(text):
        if item == "estimate":
            out = {u: "estimate" for u in inputs}
            continue
        if "=" not in item:
            raise InputError(f"ss: --delay {item!r}: give INPUT=SECONDS or INPUT=estimate "
                             f"(inputs: {', '.join(inputs)}), or estimate")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in inputs:
            raise InputError(f"ss: --delay {item}: '{k}' is not an --input ({', '.join(inputs)})")
        if v == "estimate":
            out[k] = v
            continue
        try:
            out[k] = float(v)
            if not out[k] >= 0:
                raise ValueError
        except ValueError:
            raise InputError(f"ss: --delay {item}: the delay must be seconds ≥ 0 or "
                             "'estimate'") from None
    return out


def record_signals(rec, inputs, outputs, need: int):
    t = rec.uniform_time(need, "a state-space model", any_rate=True)
    U = np.column_stack([rec.signal(u) for u in inputs])
    Y = np.column_stack([rec.signal(y) for y in outputs])
    return t, U, Y, float(np.median(np.diff(t)))


class StateSpace(Experiment):
    name = "ss"
    rig_kind = None
    summary = "MIMO state space: subspace start, output or prediction error (as ssest)"
    no_start = ("its start is the data's subspace model, refined; the canonical form it "
                "reports is found from the fit")
    listing = 205                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "ss": ("heli-id fit ss {C}arx_prbs.csv --input u1 --output y_elev --order 2:4 "
               "--validate {C}arx_prbs_validation.csv -o ss.toml",
               ()),
    }
    table_columns = ("t",)
    options = (
        Option("input", str, "u1", "input signal(s), comma separated (repeat --input)",
               repeatable=True),
        Option("output", str, "y_elev", "output signal(s), comma separated (repeat --output)",
               repeatable=True),
        Option("order", str, "4", "number of states N, or a range A:B (the order by BIC)"),
        Option("criterion", str, "oe", "output error (simulation) or prediction error with an "
               "innovations gain K", choices=("oe", "pem")),
        Option("time", str, "continuous", "continuous-time A, B (ZOH at Ts) or discrete at Ts",
               choices=("continuous", "discrete")),
        Option("structure", str, "auto", "coupled: modes shared by the outputs (ssest's full "
               "form); per-output: each output its own modes, driven by every input; auto: "
               "coupled when the record shows a mode in two outputs at >= 3 stderr, on "
               "each half of the record too",
               choices=("auto", "coupled", "per-output")),
        Option("x0", str, "estimate", "initial state per record: estimated, or zero",
               choices=("estimate", "zero")),
        Option("delay", str, None, "input delay INPUT=SECONDS or INPUT=estimate (repeatable), "
               "or estimate (every input); whole samples", repeatable=True),
        Option("offset", str, "auto", "operating point: auto (none for a log starting at rest "
               "at 0), estimate (u0 = the inputs' mean, y0 fitted), none",
               choices=("auto", "estimate", "none")),
        Option("feedthrough", bool, False, "estimate D (default D = 0)"),
        Option("stable", bool, True, "keep the poles in the closed left half plane (integrators "
               "allowed), as a simulation-focused ssest does"),
    ) + validate_options()

    def gives(self, options):
        return ()

    def check_record(self, record, options):
        check_columns(record, self.name, options)

    def _prepare(self, records, options):
        inputs, outputs = _names(options["input"]), _names(options["output"])
        if not inputs or not outputs:
            raise InputError("ss: give at least one --input and one --output")
        dup = sorted(set(inputs) & set(outputs))
        if dup:
            raise InputError(f"ss: '{dup[0]}' is both an --input and an --output")
        orders = parse_order(options["order"])
        need = max(60, 10 * max(orders) * (len(inputs) + len(outputs)))
        sigs = [record_signals(r, inputs, outputs, need) for r in records]
        Ts = sigs[0][3]
        for rec, s in zip(records, sigs):
            if abs(s[3] - Ts) > 1e-6 * Ts:
                raise InputError(f"{rec.label}: sample time {s[3]:g} s differs from "
                                 f"{records[0].label}'s {Ts:g} s: records fitted jointly "
                                 "share one")
        for j, u in enumerate(inputs):
            if all(np.ptp(s[1][:, j]) == 0 for s in sigs):
                raise InputError(f"{records[0].label}: column '{u}' is constant: it excites "
                                 "nothing (drop it from --input, or give a window where it "
                                 "moves)")
        rest = all(np.all(s[1][0] == 0) and np.all(s[2][0] == 0) for s in sigs)
        offset = options["offset"] == "estimate" or (options["offset"] == "auto" and not rest)
        u0 = (np.mean(np.vstack([s[1] for s in sigs]), axis=0) if offset
              else np.zeros(len(inputs)))
        return inputs, outputs, orders, sigs, Ts, offset, u0

    def _fit(self, records, upstream, options, init):
        from heli_id.kinds.ss.fit import fit_ss

        inputs, outputs, orders, sigs, Ts, offset, u0 = self._prepare(records, options)
        setup = dict(Ts=Ts, continuous=options["time"] == "continuous",
                     pem=options["criterion"] == "pem", x0=options["x0"] == "estimate",
                     offset=offset, direct=bool(options["feedthrough"]),
                     stable=bool(options["stable"]))
        spec = parse_delays(options["delay"], inputs)
        for u, v in spec.items():
            if v != "estimate":
                check_delay("ss", v, records, f"--delay {u}=", inputs=[u])
        delays = self._delays(spec, sigs, u0, Ts, orders, setup)
        data = [(shift(U - u0, delays), Y) for _, U, Y, _ in sigs]
        units = ([records[0].unit(u) for u in inputs], [records[0].unit(y) for y in outputs])
        try:
            f = fit_ss(data, orders, names_in=inputs, names_out=outputs, units=units,
                       structure=options["structure"], **setup)
        except (ValueError, np.linalg.LinAlgError) as e:
            raise FitError(f"ss: {e}") from None
        res = ExperimentResult(experiment=self.name, parameters={},
                               diagnostics={"x0": options["x0"]})
        res.warnings.extend(w for w in (r.time_hint() for r in records) if w)
        self._numbers(res, f, inputs, outputs, units, u0, delays, Ts)
        self._rmse(res, f, data, outputs, units)
        if len(outputs) > 1:
            res.notes.append(structure_note(f, options["structure"]))
        self._figures(res, f, records, sigs, data, inputs, outputs, units)
        if setup["pem"]:               # what a validation's simulation is compared with
            sim = validate_model(f.model, records, inputs, outputs, u0, delays, Ts,
                                 t_start=None, t_end=None, x0=x0_mode(options))
            fp = [r.by_output() for r in sim]
            res.diagnostics["fit_percent_simulation"] = (
                float(np.mean([v[""] for v in fp])) if len(outputs) == 1 else
                {y: float(np.mean([v[y] for v in fp])) for y in outputs})
        if options.get("validate"):
            self._validation(res, f, options, inputs, outputs, u0, delays, Ts)
        return res

    def _delays(self, spec, sigs, u0, Ts, orders, setup) -> list[int]:
        """Whole-sample delays per input; 'estimate': the best subspace start, per input in
        turn, over 0 … MAX_DELAY_S."""
        from heli_id.kinds.ss import subspace as sub

        d = [0 if v == "estimate" else int(round(v / Ts)) for v in spec.values()]
        for j, v in enumerate(spec.values()):
            if v != "estimate":
                continue
            scores = []
            for k in range(int(MAX_DELAY_S / Ts) + 1):
                trial = d[:j] + [k] + d[j + 1:]
                data = [(shift(U - u0, trial), Y) for _, U, Y, _ in sigs]
                m = sub.subspace(data, orders[-1], x0=setup["x0"], offset=setup["offset"],
                                 direct=setup["direct"])
                scores.append(float(np.nanmean(m.fit_percent)))
            d[j] = int(np.nanargmax(scores))
        return d

    def _numbers(self, res, f, inputs, outputs, units, u0, delays, Ts):
        from heli_id.kinds import ss as ssm
        from heli_id.kinds.ss.file import to_matrices

        S, fit = f.model.setup, f.fit
        for k, name in enumerate(fit.names):
            if not name.startswith(("x0_", "offset_")):
                res.parameters[name] = Parameter(float(fit.values[k]), fit.units[k],
                                                 float(fit.stderr[k]), self.name)
        se = ssm.canonical_stderr(S, f.canon, fit.stderr, len(f.yhat))
        utext = {"A": "1/s" if S.continuous else "1", "B": "see the B_* parameters",
                 "C": "see the C_* parameters", "D": "output units / input units",
                 "K": "state units / output units"}
        res.matrices.update(to_matrices(f.model, se, inputs=inputs, outputs=outputs, u0=u0,
                                        delays_s=np.asarray(delays) * Ts, units_text=utext))
        single = len(outputs) == 1
        fp = dict(zip(outputs, f.fit_percent))
        gain = {f"{y}/{u}": {"value": float(f.gain[a, j]), "stderr": float(f.gain_se[a, j]),
                             "unit": unit_ratio(units[1][a], units[0][j])}
                for a, y in enumerate(outputs) for j, u in enumerate(inputs)}
        res.diagnostics.update({
            **fit.diagnostics(), **f.stderr_kind, "order": S.n, "criterion": "pem" if S.pem else "oe",
            "time": "continuous" if S.continuous else "discrete", "Ts": Ts,
            "fit_percent": fp[outputs[0]] if single else fp, "fit_percent_kind":
                "prediction (one step)" if S.pem else "simulation",
            "poles_continuous": [[p["re"], p["im"]] for p in f.poles],
            "poles_stderr": [[p["re_se"], p["im_se"]] for p in f.poles],
            "poles_discrete": [[p["re"], p["im"]] for p in f.poles_discrete],
            "static_gain": gain, "singular_values": [float(v) for v in f.singular_values],
            "delays_s": dict(zip(inputs, (np.asarray(delays) * Ts).tolist())),
            "offset": "estimated" if S.offset else "none", "refinement": f.status,
            "decimation_for_start": f.decimation, "structure": f.structure,
            "shared_modes": [{"entry": n, "value": v, "stderr": e} for n, v, e in f.shared],
            "orders": [{"n": t.n, "singular_value": t.singular_value, "start_fit": t.start_fit,
                        "fit": t.fit, "bic": t.bic} for t in f.trials]})
        res.tables.append(Table("orders (fit % per output: subspace start → refined)",
                                ["n", "singular value", "start fit %", "fit %", "BIC"],
                                [[t.n, f"{t.singular_value:.4g}",
                                  ", ".join(f"{v:.1f}" for v in t.start_fit),
                                  ", ".join(f"{v:.1f}" for v in t.fit), f"{t.bic:.1f}"]
                                 for t in f.trials]))
        if len(f.trials) > 1 and S.n == f.trials[-1].n:
            res.warnings.append(f"the order chosen ({S.n}) is the top of the range: try a "
                                "wider --order range")
        if f.status != "converged":
            res.warnings.append(f"the refinement stopped ({f.status}): the model may not be "
                                "at the optimum")
        res.warnings.extend(fit.identifiability.warnings[:3])
        res.notes.append(f"{S.n} states, {'prediction' if S.pem else 'output'} error, "
                         + ", ".join(f"{y} {v:.2f} %" for y, v in fp.items())
                         + "; poles " + ", ".join(pole_text(p) for p in f.poles))

    @staticmethod
    def _rmse(res, f, data, outputs, units):
        """Each output's RMSE in its unit (``rmse``, ``ssr`` and ``aic`` of the diagnostics
        are the weighted fit's: each output's residual times ``residual_weights``)."""
        e = np.vstack([Y - yh for (_, Y), yh in zip(data, f.yhat)])
        res.diagnostics["rmse_outputs"] = {y: float(np.sqrt(np.mean(e[:, a] ** 2)))
                                           for a, y in enumerate(outputs)}
        res.diagnostics["rmse_unit"] = dict(zip(outputs, units[1]))
        if f.weights is not None:
            res.diagnostics["residual_weights"] = {
                y: {"value": float(w), "unit": f"1/{u}" if u not in ("", "1") else "1"}
                for y, w, u in zip(outputs, f.weights, units[1])}

    def _figures(self, res, f, records, sigs, data, inputs, outputs, units):
        for a, y in enumerate(outputs):
            traces = [Trace(t, Yd[:, a], yh[:, a], None, rec.label)
                      for rec, (t, _, _, _), (_, Yd), yh in zip(records, sigs, data, f.yhat)]
            out = output_residuals(traces, [Ud for Ud, _ in data], inputs, units[1][a])
            res.diagnostics.setdefault("residual_tests", {})[y] = {
                "whiteness_p": out.tests["whiteness_p"],
                "input_residual_p": out.tests.get("input_residual_p", {})}
            res.warnings.extend(f"{y}: {w}" for w in out.warnings)
            res.figures.extend(simulation_figures(f"ss_{y}", traces, out.check, y, units[1][a],
                                                  out.figure_input, kind="simulation"
                                                  if not f.model.setup.pem else "prediction"))
        self._contributions(res, f, data, inputs, outputs)
        res.figures.append(pole_figure(f))
        sv = f.singular_values
        res.figures.append(Figure("ss_singular_values", "index [1]", "singular value [1]",
                                  [Series(np.arange(1, sv.size + 1), sv, "σ_k", "points")],
                                  yscale="log", caption="subspace singular values: the order "
                                  "is where they drop"))
        res.figures.extend(model_bode(f.model, data, inputs, outputs, units))

    def _contributions(self, res, f, data, inputs, outputs):
        """How much of each output's variation each input explains in the fitted model (its
        simulation from rest with that input alone, relative to the measured spread): the
        pairs the records excite, and those they hardly do."""
        from heli_id.kinds import ss as ssm

        share = {}
        for j, u in enumerate(inputs):
            alone = [(np.where(np.arange(U.shape[1]) == j, U, 0.0), Y) for U, Y in data]
            m = ssm.Model(setup=f.model.setup, A=f.model.A, B=f.model.B, C=f.model.C,
                          D=f.model.D, K=f.model.K, x0=[np.zeros(f.model.setup.n)] * len(data),
                          offset=np.zeros(len(outputs)))
            sim = ssm.predict(m, alone) if not f.model.setup.pem else None
            if sim is None:
                continue
            for a, y in enumerate(outputs):
                ys = np.concatenate([s_[:, a] - s_[:, a].mean() for s_ in sim])
                yd = np.concatenate([Y[:, a] - Y[:, a].mean() for _, Y in data])
                share[f"{y}/{u}"] = float(100 * np.linalg.norm(ys) / max(np.linalg.norm(yd),
                                                                           1e-300))
        res.diagnostics["input_contribution_percent"] = share
        weak = [k for k, v in share.items() if v < 5]
        if share:
            res.notes.append("each input alone drives in the model this share of each "
                             "output's measured spread (the pairs the records excite; over "
                             "100 %: the inputs' parts cancel): "
                             + ", ".join(f"{k} {v:.0f} %" for k, v in share.items())
                             + (f"; hardly seen: {', '.join(weak)} (under 5 %: the records "
                                "tell little about these couplings)" if weak else ""))

    def _validation(self, res, f, options, inputs, outputs, u0, delays, Ts):
        vx0 = x0_mode(options)
        t0, t1 = window_of(options)
        figs: list = []
        recs = validate_model(f.model, options["validate"], inputs, outputs, u0, delays, Ts,
                              t_start=t0, t_end=t1, x0=vx0, figures=figs,
                              window_options=window_names(options))
        res.figures.extend(figs)
        res.diagnostics["validation"] = [r.to_json() for r in recs]
        # the first record's fit % under the key models-and-linear.md names (kept for scripts)
        res.diagnostics["validation_fit_percent"] = recs[0].fit_percent
        res.warnings.extend(carry_over_warnings(res.diagnostics.get(
            "fit_percent_simulation", res.diagnostics["fit_percent"]), recs))


def structure_note(f, asked: str) -> str:
    """Which structure the model has, and why (auto: the shared modes the record shows, or
    the test that kept each output to its own, :mod:`heli_id.kinds.ss.structure`)."""
    if f.structure == "coupled":
        why = ("asked for" if asked == "coupled" else f.why or (
            "a mode shows in a second output: " + ", ".join(
                f"{n} = {v:.3g} ± {e:.2g}" for n, v, e in f.shared[:4])
            if f.shared else "every output needs a state of its own for per-output"))
        return f"structure: coupled (modes shared by the outputs; {why})"
    why = ("asked for" if asked == "per-output" else
           (f.why or "the coupled fit showed no mode in a second output beyond 3 standard "
            "errors") + "; a shared mode the record cannot determine carries one output's "
           "drift into another on the next record")
    return (f"structure: per-output (each output its own modes, driven by every input; "
            f"{why}; --structure coupled shares them)")


def shift(U, delays):
    from heli_id.kinds.ss import shift_inputs

    return shift_inputs(U, delays)


def unit_ratio(a, b):
    from heli_id.kinds.ss.fit import unit_ratio as r

    return r(a, b)


def pole_text(p) -> str:
    im = f"{p['im']:+.4g}j" if p["im"] else ""
    return f"{p['re']:.4g}{im} (± {max(p['re_se'], p['im_se']):.2g}) 1/s"


def pole_figure(f) -> Figure:
    re = [p["re"] for p in f.poles]
    im = [p["im"] for p in f.poles]
    return Figure("ss_poles", "Re s [1/s]", "Im s [rad/s]",
                  [Series(re, im, "poles", "errorbar",
                          yerr=[p["im_se"] for p in f.poles])],
                  caption="poles of the state-space model (continuous time), ± 1 stderr in Im")


def model_bode(model, data, inputs, outputs, units, prefix: str = "ss") -> list[Figure]:
    """Per input-output pair: the model's Bode plot over the data's frequency response
    (spa over every input together) with its band."""
    from heli_id.kinds.frf import estimator as frf

    U = np.vstack([u for u, _ in data])
    Y = np.vstack([y for _, y in data])
    if np.any(np.ptp(U, axis=0) == 0):
        return []
    S = model.setup
    est = frf.spa(U, Y, S.Ts)
    G = est.G.reshape(est.G.shape[0], len(outputs), len(inputs))
    se = est.stderr.reshape(G.shape)
    coh = est.coherence.reshape(G.shape)
    sysd = model.discrete()
    Gm = frf.response(sysd.A, sysd.B, sysd.C, sysd.D, est.freq_hz, S.Ts)
    figs = []
    for a, y in enumerate(outputs):
        for j, u in enumerate(inputs):
            figs += bode_figures(f"{prefix}_{y}_{u}", est.freq_hz, G[:, a, j], se[:, a, j],
                                 [("model", est.freq_hz, Gm[:, a, j])],
                                 title=f"{y}/{u} (spa, resolution {est.resolution_hz:.3g} Hz)",
                                 coherence=coh[:, a, j],
                                 unit=unit_ratio(units[1][a], units[0][j]))
    return figs


def validate_model(model, vrecs, inputs, outputs, u0, delays, Ts_fit, *, t_start, t_end, x0,
                   x0_fit=None, figures=None, source="the model",
                   window_options=("--t-start", "--t-end")):
    """Validation records of a model on records (the ones ``--validate`` loaded); a
    simulation that overflows refused, naming ``source`` (the parameter file);
    ``window_options``: the names a window past a record is refused under."""
    from heli_id.kinds.base import finite_simulation
    from heli_id.kinds.ss.file import StoredModel, at_sample_time, simulate_record

    stored = StoredModel(model=model, inputs=inputs, outputs=outputs, u0=np.asarray(u0),
                         delays_s=np.asarray(delays) * Ts_fit,
                         x0_fit=x0_fit if x0_fit is not None else
                         (model.x0[0] if model.x0 else None))
    out = []
    for rec in vrecs:
        if t_start is not None or t_end is not None:
            rec = rec.window(t_start, t_end, window_options)
        t, U, Y, Ts = record_signals(rec, inputs, outputs, 20)
        m = at_sample_time(stored, Ts, rec.label)
        d = [int(round(s / Ts)) for s in stored.delays_s]
        yh = simulate_record(m, shift(U - stored.u0, d), Y, x0, stored.x0_fit)
        finite_simulation(source, rec.label, t, dict(zip(outputs, yh.T)))
        out.append(validation_record(file=rec.label, t=t, y=dict(zip(outputs, Y.T)),
                                     yhat=dict(zip(outputs, yh.T)), x0=x0,
                                     single=len(outputs) == 1,
                                     units={y: rec.unit(y) for y in outputs}))
        if figures is not None:
            for a, y in enumerate(outputs):
                fp = out[-1].fit_percent
                v = fp if not isinstance(fp, dict) else fp[y]
                figures.append(Figure(f"ss_{y}_validation", "t [s]",
                                      f"{y} [{rec.unit(y)}]",
                                      [Series(t, Y[:, a], "measured"),
                                       Series(t, yh[:, a], f"model ({v:.1f} %)", "dashed")],
                                      caption=f"{rec.label}: validation (simulation, initial "
                                              f"state {x0})"))
    return out

