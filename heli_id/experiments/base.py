"""The small protocol every experiment follows.

An experiment declares what it needs (upstream parameters, by option), what it gives
(parameters with units), its options, and the categorical columns it reads. The CLI, the batch
runner and the reports are driven by those declarations: adding an experiment is one module
and one entry in :mod:`heli_id.experiments` (the registry, which holds its name, rig and
summary).

The public :meth:`Experiment.fit` validates everything once, at the edge (options, upstream
parameters, ``--init`` keys, the time window), then calls the private hook ``_fit``.
Experiments return figures as plain data (:class:`heli_id.report.figures.Figure`); only
:mod:`heli_id.report` draws. Figures that cost computation of their own (cost profiles) are
returned as ``deferred`` callables, evaluated only when a report is drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.io.params import MAX_MAGNITUDE, Parameter, ParameterSet
from heli_id.io.record import Record
from heli_id.experiments.outcome import ExperimentResult  # noqa: F401 (the result type, re-exported)


@dataclass(frozen=True)
class ParamSpec:
    key: str
    unit: str
    description: str


def names(value: Any) -> list[str]:
    """The names of a repeatable option: a list (or tuple) of str, or one str whose names
    are comma separated (the interface's ``--output a,b`` and a manifest's ``"a,b"``)."""
    if value is None:
        return []
    parts = [value] if isinstance(value, str) else list(value)
    return [n.strip() for p in parts for n in str(p).split(",") if n.strip()]


@dataclass(frozen=True)
class Option:
    """One experiment option (``--name`` on the command line, ``options`` in manifests)."""

    name: str
    type: type
    default: Any
    help: str
    choices: tuple[str, ...] | None = None
    path: bool = False           # a data file: loaded as records; manifests resolve it
    file: bool = False           # a file the experiment reads itself (a model file), or a
    #                              bundled name (no '.' nor '/'): manifests resolve the former
    multiple: bool = False       # repeatable: a list of values (one value is a list of one)
    repeatable: bool = False     # given several times on the command line (--input u1
    #                              --input u2; a str "u1,u2" from a manifest too): a list
    #                              of names (:func:`names`) end to end
    bounds: tuple[float, float] | None = None    # a number's range (sizes a run can afford)
    least: tuple[float, str] | None = None       # a number's smallest meaningful value and
    #                                              why; 0: a positive number (0 excluded)

    def coerce(self, value: Any, experiment: str) -> Any:
        if self.repeatable:
            if not isinstance(value, (str, list, tuple)) or not all(
                    isinstance(v, str) for v in ([value] if isinstance(value, str) else value)):
                raise InputError(f"{experiment}: option '{self.name}' = {value!r}: give names "
                                 "(a str, or a list of str)")
            return names(value)
        if self.multiple:
            values = list(value) if isinstance(value, (list, tuple)) else [value]
            return [replace(self, multiple=False).coerce(v, experiment) for v in values]
        where = f"{experiment}: option '{self.name}'"
        if self.choices is not None:
            if str(value) not in self.choices:
                raise InputError(f"{where} is {value!r}; choose one of {', '.join(self.choices)}")
            return str(value)
        try:
            if self.type is bool:
                if isinstance(value, str):
                    if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                        raise ValueError
                    return value.lower() in ("true", "1", "yes")
                return bool(value)
            if self.type is int and isinstance(value, float) and not value.is_integer():
                raise ValueError
            v = self.type(value)
        except (TypeError, ValueError):
            raise InputError(f"{where} = {value!r} is not a {self.type.__name__}") from None
        if isinstance(v, float) and not math.isfinite(v):
            raise InputError(f"{where} must be finite")
        if self.least is not None and not (v >= self.least[0] if self.least[0] else v > 0):
            raise InputError(f"{where} = {v!r}: must be "
                             + (f"at least {self.least[0]:g}" if self.least[0] else "positive")
                             + f" ({self.least[1]})")
        if self.bounds is not None and not self.bounds[0] <= v <= self.bounds[1]:
            raise InputError(f"{where} = {v!r}: must be from {self.bounds[0]:g} to "
                             f"{self.bounds[1]:g}")
        return v


COMMON_TIME_OPTIONS = (
    Option("t_start", float, None, "use only samples with t >= T_START [s]"),
    Option("t_end", float, None, "use only samples with t <= T_END [s]"),
)


class Experiment:
    """Base of every experiment. Subclasses set the class attributes and implement ``_fit``."""

    name: ClassVar[str]
    rig_kind: ClassVar[str | None] = None      # as in the registry; None: any rig
    options: ClassVar[tuple[Option, ...]] = ()
    categorical: ClassVar[tuple[str, ...]] = ()
    table_columns: ClassVar[tuple[str, ...]] = ()
    time_series: ClassVar[bool] = True

    # the registry (heli_id.experiments) reads name, rig_kind, summary and listing from the
    # class's source, without importing it: plain literals here
    summary: ClassVar[str] = ""           # one line for `heli-id fit --help`
    listing: ClassVar[int] = 1000         # its place among its rig's experiments there
    uses_init: ClassVar[bool] = False     # _fit starts from --init values
    no_start: ClassVar[str] = ""          # why --init has nothing to start, where it has not
    # the examples of `fit NAME --help`, run in order by tests/test_help.py: step name ->
    # (command, the steps whose files it reads); {C}, {Q}, {T} stand for the bundled CE150,
    # Quanser and twin-rotor data folders, {RIG}, {QRIG} for the rig files `heli-id demo`
    # writes; a command starting with "#" is a comment, shown and not run
    examples: ClassVar[dict[str, tuple[str, tuple[str, ...]]]] = {}

    # ---------------------------------------------------------- declarations
    def needs(self, options: Mapping[str, Any]) -> tuple[str, ...]:
        """Upstream parameter keys that must be present (may depend on options)."""
        return ()

    def uses(self, options: Mapping[str, Any]) -> tuple[str, ...]:
        """Upstream parameter keys read when present (needed only for some inputs)."""
        return ()

    def missing_hint(self, records, options: Mapping[str, Any]) -> str:
        """Appended to the refusal when needed parameters are missing: another way out, if the
        experiment has one (``"; or …"``)."""
        return ""

    def gives(self, options: Mapping[str, Any]) -> tuple[ParamSpec, ...]:
        raise NotImplementedError

    def all_options(self) -> tuple[Option, ...]:
        return self.options + (COMMON_TIME_OPTIONS if self.time_series else ())

    def resolve_options(self, options: Mapping[str, Any] | None) -> dict[str, Any]:
        spec = {o.name: o for o in self.all_options()}
        given = dict(options or {})
        unknown = sorted(set(given) - set(spec))
        if unknown:
            raise InputError(f"{self.name}: unknown option {', '.join(repr(u) for u in unknown)} "
                             f"(options: {', '.join(spec) or 'none'})")
        out = {}
        for name, o in spec.items():
            v = given.get(name, o.default)
            out[name] = None if v is None else o.coerce(v, self.name)
        return out

    # ---------------------------------------------------------------- fitting
    def fit(self, records: Sequence[Record], upstream: ParameterSet | None = None,
            options: Mapping[str, Any] | None = None,
            init: Mapping[str, float] | None = None,
            attached: Mapping[str, list[Record]] | None = None) -> ExperimentResult:
        """Validate at the edge, then fit. See the experiment's module docstring.

        Options naming files (``Option.path``) reach ``_fit`` as the records of those files:
        ``attached`` holds them as the runner loaded them (with ``--set``, ``--run``, hashes);
        without it they are loaded here."""
        opts = self.resolve_options(options)
        upstream = upstream or ParameterSet()
        if not records:
            raise InputError(f"{self.name}: no data given")
        for rec in records:
            self.check_record(rec, opts)
        missing = [k for k in self.needs(opts) if k not in upstream]
        if missing:
            raise InputError(missing_text(self.name, missing) + self.missing_hint(records, opts))
        gives = {p.key for p in self.gives(opts)}
        init = dict(init or {})
        bad = sorted(set(init) - gives - set(self.init_names(opts)))
        if bad:
            raise InputError(self._init_refused(bad[0], gives, opts))
        for k, v in init.items():
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)
                                           and abs(v) <= MAX_MAGNITUDE):
                raise InputError(f"{self.name}: --init {k}={v!r}: a starting value is a finite "
                                 f"number of magnitude at most {MAX_MAGNITUDE:g}")
            if k in self.positive_parameters() and not v > 0:
                raise InputError(f"{self.name}: --init {k}={v:g}: {k} is positive (its bound: "
                                 f"> 0{self.schema_unit(k)}); start it from a positive value")
        if self.time_series and (opts.get("t_start") is not None or opts.get("t_end") is not None):
            records = [r.window(opts["t_start"], opts["t_end"]) if "t" in r.columns else r
                       for r in records]
        run_opts = dict(opts)
        for o in self.all_options():
            if o.path and opts.get(o.name) is not None:
                recs = (attached or {}).get(o.name)
                if recs is None:
                    from heli_id.io.load import load_records

                    paths = opts[o.name] if o.multiple else [opts[o.name]]
                    recs = [r for p in paths for r in load_records(p, categorical=self.categorical)]
                run_opts[o.name] = list(recs)
        result = self._fit(list(records), upstream, run_opts, init)
        runaway(self.name, result)
        said = same_records(records) + stderr_caveats(result) + ([] if self.uses_init else [
            f"--init {k}: not used: {self.no_start or 'this fit needs no starting value'}"
            for k in sorted(init)])
        return replace(result, options={k: v for k, v in opts.items() if v is not None},
                       warnings=list(result.warnings) + said + significance_warnings(result))

    def positive_parameters(self) -> tuple[str, ...]:
        """The parameters positive by their physics on this experiment's rig (the schema's:
        :data:`heli_id.io.schema.RULES`): a fit keeps them above 0, an --init starts there."""
        from heli_id.io.schema import RULES

        return RULES.get(self.rig_kind or "", ({}, ()))[1]

    def schema_unit(self, key: str) -> str:
        """A rig parameter's unit in the schema as " UNIT" ("" when it has none or is 1)."""
        from heli_id.io.schema import RULES

        unit = RULES.get(self.rig_kind or "", ({}, ()))[0].get(key, "1")
        return "" if unit == "1" else f" {unit}"

    def _init_refused(self, key: str, gives, opts) -> str:
        """The line for an --init the fit has no use for: what it does start, or why it
        starts nothing (``no_start``)."""
        starts = [n for n in self.init_names(opts) if "." not in n]
        said = [f"it fits {', '.join(sorted(gives))}"] if gives else []
        said += [f"it starts {', '.join(starts)}"] if starts else []
        if said and self.no_start:
            said.append(self.no_start)
        if said:
            return (f"{self.name}: --init {key}: not a parameter this experiment "
                    f"{'fits' if gives else 'starts'} (" + "; ".join(said) + ")")
        return (f"{self.name}: --init {key}: this fit takes no starting values"
                + (f" ({self.no_start})" if self.no_start else ""))

    def init_names(self, options: Mapping[str, Any]) -> Sequence[str]:
        """Names besides the parameters it gives that ``--init`` may start (a grey-box
        model's initial states)."""
        return ()

    def check_record(self, record: Record, options: Mapping[str, Any]) -> None:
        """Refuse a record that cannot be this experiment's with these options (before the
        upstream parameters are looked at: the wrong axis's log is named as such). It sees
        the whole record, before --t-start/--t-end cut it: check columns, not samples."""

    def path_options(self, options: Mapping[str, Any]) -> dict[str, str | list[str]]:
        """The options that name files, as given (for the runner to load and hash; a
        repeatable option's value is the list of its files)."""
        opts = self.resolve_options(options)
        return {o.name: opts[o.name] for o in self.all_options()
                if o.path and opts.get(o.name) is not None}

    def file_options(self, options: Mapping[str, Any]) -> dict[str, str]:
        """The options naming files the experiment reads itself (hashed, never overwritten)."""
        opts = self.resolve_options(options)
        return {o.name: opts[o.name] for o in self.all_options()
                if o.file and opts.get(o.name) is not None}

    def _fit(self, records: list[Record], upstream: ParameterSet, options: dict[str, Any],
             init: dict[str, float]) -> ExperimentResult:
        raise NotImplementedError

    # -------------------------------------------------- helpers for _fit
    def upstream_values(self, upstream: ParameterSet, options: Mapping[str, Any]) -> dict[str, float]:
        """Values of every needed parameter, and of the used ones that are present."""
        vals = {k: upstream.value(k, needed_by=self.name) for k in self.needs(options)}
        vals.update({k: upstream.value(k) for k in self.uses(options) if k in upstream})
        return vals

    def upstream_used(self, upstream: ParameterSet, options: Mapping[str, Any]) -> dict[str, Parameter]:
        """The needed and used upstream parameters that are present (for the provenance)."""
        keys = tuple(self.needs(options)) + tuple(self.uses(options))
        return {k: upstream.get(k) for k in keys if k in upstream}

    def one_record(self, records: Sequence[Record], what: str = "record") -> Record:
        """The one record this experiment takes; several are refused, not ignored."""
        if len(records) != 1:
            runs = [r.run for r in records if r.run]
            if runs and len({r.path for r in records}) == 1:
                raise InputError(f"{records[0].path}: holds {len(runs)} runs ({', '.join(runs)}); "
                                 f"{self.name} takes one {what}: pick it with --run NAME")
            raise InputError(f"{self.name}: give one {what} (got {len(records)}: "
                             f"{', '.join(r.label for r in records)})")
        return records[0]


# ------------------------------------------------------------------ helpers
def same_records(records: Sequence[Record]) -> list[str]:
    """A warning per record whose samples repeat an earlier one's (the same log given twice,
    or a copy): fitted together, its information counts twice and the standard errors come
    out √2 too small."""
    import hashlib

    seen: dict[str, str] = {}
    out = []
    for rec in records:
        h = hashlib.sha256()
        for name in sorted(rec.columns):
            h.update(name.encode() + b"\0" + np.ascontiguousarray(rec.columns[name]).tobytes())
        key = h.hexdigest()
        if key in seen:
            out.append(f"{rec.label} holds the same samples as {seen[key]}: fitted together, "
                       "they count the same data twice (standard errors √2 too small); give "
                       "each record once")
        else:
            seen[key] = rec.label
    return out


def stderr_caveats(result) -> list[str]:
    """The fit's caveat on its own standard errors (``stderr_caveat`` of the diagnostics, or
    of an output's under ``outputs``: :func:`heli_id.solvers.uncertainty.
    coloured_residual_errors`), as warnings."""
    d = result.diagnostics
    out = [str(d["stderr_caveat"])] if d.get("stderr_caveat") else []
    per = d.get("outputs")
    if isinstance(per, Mapping):
        out += [f"{o}: {v['stderr_caveat']}" for o, v in per.items()
                if isinstance(v, Mapping) and v.get("stderr_caveat")]
    return out


def runaway(name: str, result) -> None:
    """Refuse a result no parameter file can hold: a value or matrix entry that is not
    finite or exceeds what every reader takes (:data:`MAX_MAGNITUDE`): the fit ran off along
    a direction the data do not close (or from a start far off), and its file would be
    refused by every command that reads it. Refuse too a fit whose record determines none
    of its parameters (every error of its own infinite; an upstream parameter's infinite
    error carried into them is not the record's failure)."""
    for k, p in result.parameters.items():
        if not (math.isfinite(p.value) and abs(p.value) <= MAX_MAGNITUDE):
            raise FitError(f"{name}: {k} = {p.value:g} {p.unit}: the fit ran away (a start far "
                           "off, or a direction the data do not determine); nothing written")
    own = result.diagnostics.get("stderr_fit_only") or {}     # without the upstream's part
    fitted = [own.get(k, p.stderr) for k, p in result.parameters.items() if p.experiment == name]
    if fitted and all(se is not None and math.isinf(se) for se in fitted):
        raise FitError(f"{name}: the data determine none of its parameters where the fit "
                       "ended (every standard error infinite): a start far off, or a record "
                       "that does not excite them; nothing written")

    def numbers(v):
        if isinstance(v, (list, tuple, np.ndarray)):
            for x in v:
                yield from numbers(x)
        elif isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
            yield float(v)
    for k, m in result.matrices.items():
        v = m.get("value", []) if isinstance(m, Mapping) else m
        if not all(math.isfinite(x) and abs(x) <= MAX_MAGNITUDE for x in numbers(v)):
            raise FitError(f"{name}: the matrix {k} holds a number that is not finite or past "
                           f"{MAX_MAGNITUDE:g}: the fit ran away; nothing written")


def significance_warnings(result) -> list[str]:
    """One warning per fitted parameter whose standard error exceeds its value."""
    from heli_id.report.document import not_significant, value_text

    bad = [f"{k} = {value_text(p, minus='-')}" for k, p in result.parameters.items()
           if not_significant(p)]
    if not bad:
        return []
    one = len(bad) == 1
    return [f"{'; '.join(bad)}: {'its' if one else 'their'} standard error exceeds "
            f"{'its' if one else 'their'} value, so the data do not determine "
            f"{'it' if one else 'them'}, nor {'its' if one else 'their'} sign"]


def missing_text(experiment: str, missing: Sequence[str]) -> str:
    """Every missing upstream parameter at once, each with the command that identifies it."""
    return (f"{experiment} needs {needs_list(missing)}: give the parameter file(s) holding "
            f"{'it' if len(missing) == 1 else 'them'} with --params")


def needs_list(keys: Sequence[str]) -> str:
    """``tau_g (fit gravity-torque), a1, b1 (fit motor-static)``: keys grouped by the command
    that identifies them, in order."""
    from heli_id.experiments import givers

    who = givers()
    groups: dict[str, list[str]] = {}
    for k in keys:
        groups.setdefault(who.get(k, ""), []).append(k)
    return ", ".join(", ".join(ks) + (f" ({g})" if g else "") for g, ks in groups.items())


def propagate_upstream(core: Callable[[dict[str, float]], np.ndarray],
                       upstream: Mapping[str, Parameter]) -> np.ndarray:
    """Covariance contributed by upstream parameters' uncertainty (delta method):
    ``core(values)`` recomputes the estimate from the same data with the given upstream
    values; the upstream parameters are independent (their files carry standard errors,
    not cross-covariances)."""
    from heli_id.solvers.uncertainty import propagate_independent

    return propagate_independent(core, {k: p.value for k, p in upstream.items()},
                                 {k: p.stderr for k, p in upstream.items()})


def params_from_fit(fit, experiment: str, extra_cov: np.ndarray | None = None,
                    keys: Sequence[str] | None = None) -> dict[str, Parameter]:
    """Parameters of a FitResult, with upstream covariance added when given."""
    se = fit.stderr if extra_cov is None else fit.with_covariance(fit.covariance + extra_cov).stderr
    names = list(keys or fit.names)
    return {n: Parameter(float(v), u, float(s), experiment)
            for n, v, s, u in zip(names, fit.values, se, fit.units)}


def fit_diagnostics(fit, extra_cov: np.ndarray | None = None) -> dict[str, Any]:
    """``fit``'s diagnostics; with ``extra_cov`` (the upstream parameters' part) the intervals
    and correlations are those of the published, combined errors, and the fit's own are kept
    beside them."""
    if extra_cov is None or not np.any(extra_cov):
        return fit.diagnostics()
    d = fit.with_covariance(fit.covariance + extra_cov).diagnostics()
    d["stderr_fit_only"] = {n: float(s) for n, s in zip(fit.names, fit.stderr)}
    d["stderr_note"] = ("standard errors include the upstream parameters' uncertainty "
                        "(delta method); stderr_fit_only is this record's alone")
    return d
