"""A user's grey-box model fitted to logs (``heli-id fit greybox DATA... --model FILE|NAME``),
the way MATLAB's nlgreyest fits an idnlgrey model, on the engine of the CE150 dynamic
experiments (heli_id.solvers.greybox.engine).

The model is a model file (states, inputs and outputs named like the data's columns,
parameters with start values, bounds and units, an ode and optionally an output function;
see the README) or a bundled one, by name (the columns the data must hold, and the
parameters, which --init, --fix and --params name):

- ce150: inputs u1, u2 [MU]; outputs y_elev, y_azim [MU]; the 20 parameters of the CE150
  parameter files (k_elev … K_gyro; the encoder calibration held fixed).
- quanser: inputs v_f, v_b [V]; outputs pitch, elev, travel [rad]; K1, K_g, K2, K_l, d_p,
  d_e, d_l (the lab reports' structure; K1, K2 ≥ 0 and K_g, K_l ≤ 0, as the physics has
  them); held at what --params gives (0 otherwise): e_offset (fit encoder-offset: the model's
  elevation is the logged one plus e_offset), V_dz and e_c (fit elevation-static: the thrust
  dead band and the balance angle).
- quanser-laas: inputs Fs, Fd (scaled rotor forces); outputs travel, elev, pitch [rad]; cl,
  bl, ae1, ae2, ce, be, at, ct, bt (the LAAS benchmark structure, nlgreyest's start).

One output-error fit over every output and every record jointly: the records are simulated
with a fixed-step RK4 (as many substeps per sample as the model's fastest eigenvalue needs),
the measured inputs held over each sample, and the Jacobian comes from exact forward
sensitivities.

Outputs are weighted (--weights) by the inverse of their spread (spread, the default: each
output's standard deviation over the records), by the inverse of their noise estimated with
the fit (noise: maximum likelihood with one unknown noise level per output, as nlgreyest's
default output weight), or not at all (none). The engine starts with single shooting and
lifts the problem to multiple shooting by itself when single shooting fails or diverges
(lightly damped or nearly integrating axes far from the optimum); --shooting chooses.

Initial states (--x0): zero starts every record from rest (nlgreyest's default); estimate
estimates them all (started from the measured outputs); data holds the states measured as
outputs at their first values and estimates the rest. --init NAME=VALUE of a fitted
parameter is a start fitted beside the model's own (the model file's values, --params'),
each with its own search, the better kept and said in the notes
(:mod:`heli_id.kinds.greybox.starts`); of a held parameter, its value. --fix NAME holds a
parameter at its value; --params files give values (and standard errors, propagated into the fitted ones when
held fixed). --validate FILE simulates the fitted model on another record (its initial states
treated as in the fit, by ``validate``'s rule) and reports the fit % per output there.

A closed-loop log of an unstable or integrating axis (a Quanser in flight) drifts away from
any free-run simulation: the controller holds the rig against disturbances the model does
not see. --horizon SECONDS cuts every record into pieces that long, each started from its
own estimated state (the measured states and their rates from the data at its start), and
fits the pieces' predictions jointly: the disturbances act only over a piece, so the
parameters come back (on a virtual flight with white disturbance torques, within 1-2 % at
0.5 s). The residuals of one piece share its disturbances, so the standard errors are
cluster-robust, one cluster per piece (the white-noise ones, two to three times smaller there,
are in the diagnostics as stderr_white); strong disturbances still leave a bias of a few per
cent (a prediction-error fit with a noise model would remove it). Fit % is then of the predictions,
and --validate predicts the validation record piece by piece too, as ``heli-id validate`` of
the parameter file does (it reads the horizon the file records;
:mod:`heli_id.kinds.greybox.validation`).

Standard errors of a simulation fit (no --horizon): one residual variance per output (a pooled
s² would give the outputs weighted least the others' noise), the white-noise covariance when
every output's residuals pass the whiteness test; otherwise the Newey-West sandwich over the
residuals' correlation length (each record apart, the outputs of one sample one score; the
held parameters' part added), the white-noise ones kept as ``diagnostics.stderr_white``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      fit_diagnostics, names)
from heli_id.kinds.validating import (check_validation, record_figure, validate_options,
                                      validation_inputs, x0_mode)
from heli_id.kinds.greybox.starts import Run, attempt, best_run
from heli_id.kinds.greybox.validation import (check_horizon_x0, horizon_pieces, joined,
                                              percent_kind, validate_greybox_record)
from heli_id.solvers.greybox.modelfile import (build_problem, fit_model, residual_weights,
                                               spread_weights)
from heli_id.solvers.metrics import fit_percent
from heli_id.solvers.residuals import Trace, output_residuals
from heli_id.solvers.validation_records import carry_over_warnings
from heli_id.io.params import Parameter
from heli_id.models.modelfile import model_for  # noqa: F401 (re-exported)
from heli_id.report.figures import cost_figures, simulation_figures

#: the global search's starts by default (:mod:`heli_id.solvers.greybox.search`)
DEFAULT_STARTS = 8
#: the most --starts takes: each start is a simulation of the record and half of them a few
#: iterations more (about 0.1 s each on a 7 000-sample lab record, ten times that on a
#: 60 000-sample one): 200 is minutes at most; the Halton design fills the box long before
MAX_STARTS = 200
POOR_FIT_HINT = ("an open-loop simulation cannot follow a closed-loop log of an unstable or "
                 "integrating axis for long (fit its predictions over a short horizon: "
                 "--horizon SECONDS; compare in the loop: heli-id validate --controller), a "
                 "term may be missing from the model, or the start is poor (--init "
                 "NAME=VALUE, --x0, a shorter window with --t-start/--t-end)")


def horizon_errors(g, pieces, prob, horizon: float, diags: dict, warns: list):
    """A horizon fit's diagnostics and its cluster-robust standard errors (with too few
    pieces to estimate them the white-noise ones stay, and that is said)."""
    diags.update({"fit_percent_kind": percent_kind(horizon), "horizon_s": horizon,
                  "pieces": len(pieces)})
    if len(pieces) < 3 * len(prob.fit):
        warns.append(f"{len(pieces)} pieces of {horizon:g} s for {len(prob.fit)} parameters: too "
                     "few to tell how the disturbances correlate the residuals; the standard "
                     "errors assume white residuals and may be too small (a shorter --horizon "
                     "or a longer record)")
        diags["stderr_kind"] = "white residuals (too few pieces for cluster-robust ones)"
        return g
    from heli_id.solvers.uncertainty import cluster_covariance

    white = g.own or g.result
    own = white.with_covariance(cluster_covariance(
        white.jacobian, white.residuals, [p.t.size * prob.records[0].y.shape[1] for p in pieces]))
    diags["stderr_kind"] = ("cluster-robust, one cluster per piece (the residuals of a piece "
                            "are correlated by the disturbances it carries)")
    diags["stderr_white"] = {k: float(white.stderr[white.names.index(k)]) for k in prob.fit}
    res = own if g.upstream_cov is None else \
        own.with_covariance(own.covariance + g.upstream_cov)   # the held parameters' part
    return replace(g, result=res, own=own)


def coloured_errors(g, prob, diags: dict, notes: list):
    """A simulation fit's stderr policy: when an output's residuals fail the whiteness test,
    Newey-West errors over their correlation length (records apart, the outputs of one sample
    one score), the held parameters' part added back; the white-noise ones kept."""
    from heli_id.solvers.uncertainty import coloured_residual_errors

    white = g.own or g.result
    ny = prob.records[0].y.shape[1]
    sizes = [r.t.size * ny for r in prob.records]
    if sum(sizes) != white.residuals.size:       # not one row per sample and output
        sizes, ny = None, 1
    own, kind = coloured_residual_errors(white, all(diags.pop("residuals_white").values()),
                                         segments=sizes, rows_per_step=ny)
    if "stderr_white" in kind:
        kind["stderr_white"] = {k: kind["stderr_white"][k] for k in prob.fit}
        notes.append(f"standard errors are {kind['stderr_kind']}; the white-noise ones are in "
                     "the appendix and the parameter file (stderr_white)")
    diags.update(kind)
    if own is white:
        return g
    res = own if g.upstream_cov is None else \
        own.with_covariance(own.covariance + g.upstream_cov)   # the held parameters' part
    return replace(g, result=res, own=own)


def fit_notes(prob, preps, n_records: int, g, horizon) -> list[str]:
    where = f"{len(preps)} record(s)" if horizon is None else \
        f"{len(preps)} pieces of {horizon:g} s of {n_records} record(s)"
    notes = [f"{len(prob.fit)} parameters and {sum(sum(p.free) for p in preps)} initial "
             f"states fitted to {where}, {g.result.n_obs} residuals; "
             f"{g.shooting} shooting, {g.iterations} iterations ({g.solver_status}); "
             f"RK4 with {prob.substeps} substep(s) per sample"]
    if horizon is not None:
        notes.append(f"the residual tests and figures are of the {horizon:g} s predictions put "
                     "together: each piece restarts from its own state, so a step at a "
                     "piece's start is the model's, not the rig's")
    return notes


class GreyBox(Experiment):
    name = "greybox"
    rig_kind = None
    summary = "a grey-box ODE model file fitted by output error (as MATLAB nlgreyest)"
    uses_init = True
    listing = 210                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "greybox_why": ("# the static experiments measure tau_g, tau_gext: held, as the closed "
                        "loop cannot tell them from a1, b1, I, B (all torques scale together)",
                        ()),
        "greybox": ("heli-id fit greybox {C}closed_loop_pid.csv --model ce150 --params {RIG} "
                    "--fix tau_g --fix tau_gext --fix K_r --fix T0r --fix Tpr -o grey.toml",
                    ("demo",)),
        "greybox_flight_why": ("# a closed loop in flight: fitted as 1 s predictions, the "
                               "encoder offset from the rest log",
                               ()),
        "greybox_flight": ("heli-id fit greybox {Q}flight.csv --model quanser --params "
                           "offset.toml --horizon 1 -o qgrey.toml",
                           ("offset",)),
    }
    table_columns = ("t",)
    options = (
        Option("model", str, None, "the model: a model file (Python) or a bundled name "
               "(ce150, quanser, quanser-laas)", file=True),
        Option("x0", str, "estimate", "initial states: zero, estimate, or data (states "
               "measured as outputs held at their first values, the rest estimated)",
               choices=("zero", "estimate", "data")),
        Option("fix", str, None, "a parameter held at its value", repeatable=True),
        Option("weights", str, "spread", "output weights: spread (1/standard deviation of "
               "each output), noise (1/noise level, estimated with the fit: maximum "
               "likelihood) or none (raw squared errors: outputs in one unit only)",
               choices=("spread", "noise", "none")),
        Option("shooting", str, "auto", "single, multiple, or auto (single, lifted to "
               "multiple when that fails)", choices=("auto", "single", "multiple")),
        Option("starts", int, None, "the global search: this many space-filling starts of "
               "the model parameters (a Halton design about the start, log-scaled for "
               "positive ones, within the bounds), each refined, the best kept and the "
               "distinct optima listed; 0: the start alone (default 8; 0 with --horizon, "
               f"whose pieces start from the data; at most {MAX_STARTS})",
               bounds=(0, MAX_STARTS)),
        Option("horizon", float, None, "prediction horizon [s]: each record cut into pieces "
               "this long, every piece started from its own estimated state (measured states "
               "and their rates from the data at the start), for closed-loop logs of unstable "
               "or integrating axes that no free-run simulation follows; fit % is then of "
               "these predictions"),
    ) + validate_options("fit % per output on it")

    def gives(self, options):
        if not options.get("model"):
            return ()
        return tuple(ParamSpec(k, d.unit, f"model parameter {k}")
                     for k, d in self._model(options).parameters.items())

    def check_record(self, record, options):
        check_validation(self.name, options)

    def _model(self, options):
        if not options["model"]:
            raise InputError("greybox: give the model: --model FILE or a bundled name (ce150, "
                             "quanser, quanser-laas)")
        return model_for(options["model"])

    def init_names(self, options):
        if not options.get("model"):
            return ()
        states = self._model(options).states
        return tuple(states) + tuple(f"x0.{s}" for s in states)

    def _start(self, model, upstream, options, init):
        """The starts and the fitted names: the model's own start ("own": the model file's
        values, then --params'), and with --init of a fitted parameter --init's beside it
        ("init": the own start with those values), each searched; --init of a held
        parameter is its value in both."""
        fix = set(names(options["fix"]))
        unknown = sorted(fix - set(model.parameters) - set(self.init_names(options)))
        if unknown:
            raise InputError(f"greybox: --fix {unknown[0]}: the model has no such parameter "
                             f"or state (parameters: {', '.join(model.parameters)}; states: "
                             f"{', '.join(model.states)})")
        values = {k: (upstream.value(k) if k in upstream else d.value)
                  for k, d in model.parameters.items()}
        fit = [k for k, d in model.parameters.items() if not d.fixed and k not in fix]
        values.update({k: v for k, v in init.items() if k in values and k not in fit})
        moved = {k: float(v) for k, v in init.items() if k in fit and v != values[k]}
        starts = {"own": values, **({"init": {**values, **moved}} if moved else {})}
        for start in starts.values():
            for k, d in model.parameters.items():
                if not d.lower <= start[k] <= d.upper:
                    raise InputError(f"greybox: the start {k} = {start[k]:g} lies outside its "
                                     f"bounds [{d.lower:g}, {d.upper:g}] in {model.path}")
        if not fit:
            raise InputError("greybox: every parameter is fixed: nothing to fit")
        return starts, fit

    def _solve(self, model, preps, values, fit, upstream, options):
        """The fit; with --weights noise refitted (from the solution) with the outputs'
        estimated noise levels until they settle (at most three refits)."""
        w = spread_weights(preps) if options["weights"] != "none" else \
            np.ones(len(model.outputs))
        se = upstream.stderrs(model.parameters)
        prob = build_problem(model, preps, values, fit, w, se)
        starts = options["starts"] if options["starts"] is not None else \
            (DEFAULT_STARTS if options["horizon"] is None else 0)
        g = fit_model(model, prob, shooting=options["shooting"], starts=starts)
        passes = 0
        while options["weights"] == "noise" and np.isfinite(g.result.ssr) and passes < 3:
            w_new = residual_weights(preps, g.predictions)
            if np.all(np.abs(np.log(w_new / w)) < 0.02):
                break
            w, passes = w_new, passes + 1
            start = dict(values, **{k: g.values[k] for k in fit})
            prob = build_problem(model, _with_x0(preps, g.x0), start, fit, w, se,
                                 prob.substeps)
            g = replace(fit_model(model, prob, shooting=options["shooting"]),
                        optima=g.optima)      # the search ran on the first pass
        return prob, g, w

    def _fit_from(self, model, records, values, fit, upstream, options, init) -> Run:
        """The fit from one start (its records prepared at its values)."""
        from heli_id.models.modelfile import prepare

        whole = preps = with_state_starts(
            model, prepare(model, records, options["x0"],
                           p=[values[k] for k in model.parameters]), options, init)
        counts = None
        if options["horizon"] is not None:
            preps, counts = horizon_pieces(model, whole, values, options["horizon"])
        return Run(whole, preps, counts, *self._solve(model, preps, values, fit, upstream,
                                                      options))

    def _fit(self, records, upstream, options, init):
        model = self._model(options)
        starts, fit = self._start(model, upstream, options, init)
        horizon = options["horizon"]
        if horizon is not None and options["x0"] != "estimate":
            raise InputError(f"greybox: --x0 {options['x0']} and --horizon: with a horizon "
                             "every piece starts from its own estimated state")
        runs = {k: attempt(lambda v=v: self._fit_from(model, records, v, fit, upstream,
                                                      options, init), len(starts) == 1)
                for k, v in starts.items()}
        (whole, preps, counts, prob, g, w), start_notes, compared = best_run(
            runs, starts, fit, options["weights"])
        res = g.result
        if not np.isfinite(res.ssr):
            raise FitError("greybox: the fit diverged; try --x0 zero, --shooting multiple or "
                           "other start values (--init NAME=VALUE)")
        units = {o: records[0].unit(o) if records[0].has(o) else "" for o in model.outputs}
        shown = g if horizon is None else \
            replace(g, predictions=joined(counts, g.predictions))
        diags, figs, warns = self._checks(model, whole, shown, units, "simulation" if
                                          horizon is None else f"{horizon:g} s predictions")
        policy: list[str] = []
        if horizon is not None:
            diags.pop("residuals_white")
            g = horizon_errors(g, preps, prob, horizon, diags, warns)
        else:
            g = coloured_errors(g, prob, diags, policy)
        res = g.result
        if g.solver_status == "max_iter":
            worst = min(diags["fit_percent"], key=diags["fit_percent"].get)
            raise FitError(f"greybox: the fit did not converge in {g.iterations} iterations "
                           f"({g.shooting} shooting; {worst} followed at "
                           f"{diags['fit_percent'][worst]:.1f} %): {POOR_FIT_HINT}")
        params = self._parameters(model, prob, res, upstream)
        diags.update({**fit_diagnostics(g.own or res, g.upstream_cov), "shooting": g.shooting,
                      "iterations": g.iterations, "solver_status": g.solver_status,
                      "x0": options["x0"], "rk4_substeps": prob.substeps,
                      **({"lifted_because": g.lift_reasons, "multiple_shooting": g.lift_info}
                         if g.lift_reasons else {}),
                      "optima": optima_record(prob, g, model.outputs),
                      "output_weights": dict(zip(model.outputs, map(float, w))),
                      "weights": options["weights"],
                      "model": model_record(model),
                      "initial_states": [dict(zip(model.states, map(float, x))) for x in g.x0]})
        if g.solver_status == "stalled":
            warns.append(f"the fit stopped after {g.iterations} iterations without meeting the "
                         "convergence test (no step lowered the cost): check the fit % and the "
                         "residuals before using the values")
        poor = {k: v for k, v in diags["fit_percent"].items() if v < 50}
        if poor:
            warns.append("the model follows " + ", ".join(f"{k} at only {v:.1f} %"
                                                          for k, v in poor.items())
                         + f": {POOR_FIT_HINT}")
        warns.extend(bound_warnings(prob.lower, prob.upper, res))
        warns.extend(res.identifiability.warnings)
        vrecs = validation_inputs(options)
        if vrecs:
            checked = self._validate(model, prob, g, options, vrecs, figs)
            diags["validation"] = [r.to_json() for r in checked]
            # the first record's fit % under the key models-and-linear.md names (kept for scripts)
            diags["validation_fit_percent"] = checked[0].fit_percent
            diags["validation_fit_percent_kind"] = percent_kind(horizon)
            warns.extend(carry_over_warnings(diags["fit_percent"], checked))
        if compared:
            diags["starts"] = compared
        notes = fit_notes(prob, preps, len(whole), g, horizon) + policy + \
            optima_note(diags["optima"]) + start_notes
        warns.extend(w for w in (r.time_hint() for r in records) if w and model.rig_kind is None)
        x0 = {"value": [float(v) for v in g.x0[0]], "unit": "", "states": list(model.states),
              "state_units": list(model.state_units), "record": preps[0].label}
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, notes=notes, matrices={"x0": x0},
                                figures=figs, upstream_used=self.upstream_used(upstream, options),
                                deferred=[lambda: cost_pictures(g, res)])

    def _parameters(self, model, prob, res, upstream) -> dict[str, Parameter]:
        params = {n: Parameter(float(res.values[res.names.index(n)]), prob.units[n],
                               float(res.stderr[res.names.index(n)]), self.name)
                  for n in prob.fit}
        for k in model.parameters:
            if k not in params:
                params[k] = Parameter(float(prob.values[k]), prob.units[k],
                                      upstream.get(k).stderr if k in upstream else None,
                                      f"{self.name} (fixed)")
        return params

    def uses(self, options):
        if not options.get("model"):
            return ()
        return tuple(self._model(options).parameters)

    @staticmethod
    def _checks(model, preps, g, units=None, kind="simulation"):
        """Fit % per output (all records together), residual tests and figures per output;
        each output's residuals tested against every input
        (:func:`heli_id.solvers.residuals.output_residuals`, as ``validate`` tests them)."""
        diags, figs, warns = {"fit_percent": {}, "fit_percent_records": {},
                              "residuals_white": {}, "rmse_outputs": {}, "rmse_unit": {},
                              "residual_tests": {}}, [], []
        for j, out in enumerate(model.outputs):
            traces = [Trace(p.t, p.Y[:, j], yp[:, j], None, p.label)    # said with out
                      for p, yp in zip(preps, g.predictions)]
            res = output_residuals(traces, [p.U for p in preps], model.inputs,
                                   (units or {}).get(out, ""))
            check = res.check
            ys = np.concatenate([tr.y for tr in traces])
            yh = np.concatenate([tr.yhat for tr in traces])
            diags["fit_percent"][out] = fit_percent(ys, yh)
            diags["fit_percent_records"][out] = check.fit_percent
            diags["residuals_white"][out] = check.tests["autocorrelation"]["white"]
            diags["rmse_outputs"][out] = float(np.sqrt(np.mean((ys - yh) ** 2)))
            diags["rmse_unit"][out] = (units or {}).get(out, "")
            diags["residual_tests"][out] = res.tests
            warns.extend(f"{out}: {w}" for w in res.warnings)
            figs += simulation_figures(f"greybox_{out}", traces, check, out,
                                       (units or {}).get(out, ""), res.figure_input, kind)
        diags["fit_percent_kind"] = "simulation"
        diags["estimation_windows_s"] = [[float(p.t[0]), float(p.t[-1])] for p in preps]
        return diags, figs, warns

    def _validate(self, model, prob, g, options, vrecs, figs) -> list:
        """The fitted model on each validation record, its initial states by --validate-x0
        (fit: the first estimation record's fitted ones): the ValidationRecords; figures."""
        vals = dict(prob.values, **{k: g.values[k] for k in prob.fit})
        mode = x0_mode(options)
        check_horizon_x0(mode, options["horizon"], "--validate-x0", "greybox")
        units = {o: vrecs[0].unit(o) if vrecs[0].has(o) else "" for o in model.outputs}
        out = []
        for vrec in vrecs:
            rec, (p, yp, _) = validate_greybox_record(model, vals, vrec, mode, g.x0[0],
                                                   horizon=options["horizon"])
            out.append(rec)
            figs.extend(record_figure(f"greybox_{name}", rec, p.t, p.Y[:, j], yp[:, j], name,
                                      units[name]) for j, name in enumerate(model.outputs))
        return out


def bound_warnings(lower: dict, upper: dict, res, share: float = 0.1) -> list[str]:
    """The parameters at a bound (``lower``, ``upper``: name → bound): where the solver
    stopped on it (``res.at_bound``), or within ``share`` of their (published) standard error
    of it: the data cannot tell them from the bound, whether the optimum lies a hair inside
    (LM's active set holds a variable exactly on it; the multiple-shooting line search clips to
    it) or beyond. One rule for a whole record and a window of it: the CTU log's ct = 0.00018
    ± 0.018 1/s over its lower bound 0 is at it as much as a window's ct = 0."""
    near = [n for n, v, s in zip(res.names, res.values, res.stderr) if n not in res.at_bound
            and np.isfinite(s) and any(abs(v - b) <= share * s for b in
                                       (lower.get(n, -np.inf), upper.get(n, np.inf)))]
    at = list(res.at_bound) + near
    if not at:
        return []
    one = len(at) == 1
    how = [f"{', '.join(res.at_bound)}: the fit stopped on it"] if res.at_bound else []
    how += [f"{', '.join(near)}: within a tenth of {'its' if len(near) == 1 else 'their'} "
            "standard error"] if near else []
    return [f"{', '.join(at)} at {'its bound' if one else 'their bounds'} ({'; '.join(how)}): "
            f"the data pull {'it' if one else 'them'} to or beyond (a sign the model misses "
            "something, or the record does not excite it)"]


PROFILE_BUDGET = 5e4     # residuals × decision variables × parameters: a profile up to this
#                          (the 800-sample tanks, 5 × 3: 1.2e4, about 3 s)


def cost_pictures(g, res) -> list:
    """Each parameter's cost slice over its own curvature and, where the fit is small
    enough to re-fit the others a few hundred times (``PROFILE_BUDGET``), its profile over
    ±3 standard errors beside it: the slice says how sharply the data fix the parameter with
    the others held, the profile what its published error means."""
    from heli_id.solvers.profiles import profile

    units = dict(zip(res.names, res.units))
    slices = cost_figures(g.slices(), units)
    n_res = g.residual(res.values).size
    if n_res * len(res.names) * g.n_params > PROFILE_BUDGET:
        return slices
    names = list(res.names[:g.n_params])
    profiles = cost_figures(profile(g.residual, res, names=names), units)
    return [f for pair in zip(slices, profiles) for f in pair]


def model_record(model) -> dict:
    """What a parameter file records of its model: a bundled model's name, or the model
    file's path (made relative to the parameter file when it is written) and SHA-256."""
    import os

    from heli_id.models.modelfile import BUNDLED, bundled_path

    if model.name in BUNDLED and os.path.normpath(model.path) == os.path.normpath(
            bundled_path(model.name)):
        return {"name": model.name, "sha256": model.sha256}
    return {"path": os.path.abspath(model.path), "sha256": model.sha256}


def state_starts(model, options, init) -> tuple[dict[int, float], set[int]]:
    """The initial states --init starts (STATE=VALUE or x0.STATE=VALUE, a parameter of the
    same name winning over the bare name) and those --fix holds, by state index."""
    def index(name):
        if name.startswith("x0.") and name[3:] in model.states:
            return model.states.index(name[3:])
        if name in model.states and name not in model.parameters:
            return model.states.index(name)
        return None

    values = {index(k): float(v) for k, v in init.items() if index(k) is not None}
    fix = set(names(options["fix"]))
    held = {index(k) for k in fix} - {None}
    for i, v in values.items():
        lo, hi = model.state_bounds[i]
        if not lo <= v <= hi:
            raise InputError(f"greybox: --init {model.states[i]}={v:g} lies outside its "
                             f"bounds [{lo:g}, {hi:g}] (STATE_BOUNDS in {model.path})")
    return values, held


def with_state_starts(model, preps, options, init):
    """The records' initial states with --init's values and --fix's holds applied (every
    record alike): an --init state is estimated from there (held with --x0 zero or --fix)."""
    values, held = state_starts(model, options, init)
    if not values and not held:
        return preps
    out = []
    for p in preps:
        x0, free = np.array(p.x0, float), list(p.free)
        for i, v in values.items():
            x0[i] = v
        for i in held:
            free[i] = False
        out.append(p._replace(x0=x0, free=free))
    return out


def optima_record(prob, g, outputs) -> list[dict]:
    """The global search's distinct optima (lowest cost first): where each came from, its
    cost ½‖w⊙(ŷ − y)‖² (the weighted criterion), fit % per output and parameter values."""
    from heli_id.solvers.greybox.shooting import output_fits

    out = []
    for o in g.optima:
        res = o.fit.result
        out.append({"origin": o.origin, "cost": float(o.cost),
                    "fit_percent": dict(zip(outputs, map(float, output_fits(
                        prob, res.residuals)))),
                    "values": {k: float(res.values[res.names.index(k)]) for k in prob.fit}})
    return out


def optima_note(optima: list[dict]) -> list[str]:
    """The report's line on the global search."""
    if not optima:
        return []
    if len(optima) == 1:
        return [f"global search: every start that converged reached the same optimum "
                f"(cost {optima[0]['cost']:.6g})"]
    return ["global search: distinct optima (cost; fit %): " + "; ".join(
        f"{o['origin']} {o['cost']:.6g} (" + ", ".join(f"{k} {v:.2f} %" for k, v in
                                                     o["fit_percent"].items()) + ")"
        for o in optima) + " - the lowest kept"]


def _with_x0(preps, x0s):
    """The records started from the fitted initial states (a refit's start)."""
    return [p._replace(x0=np.asarray(x, float)) for p, x in zip(preps, x0s)]
