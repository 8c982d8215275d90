"""What every stored model kind is: :class:`StoredModel`, the typed model a parameter file
holds, and :class:`Validation`, what a model does on records it was not fitted to.

A kind's stored model is the only reader of the keys its fit wrote. It is built from a
parameter file by :meth:`StoredModel.from_params` (the file format unchanged: the kind reads
its own ``[parameters]``, ``[matrices]`` and the provenance entry of its fit) and offers:

- ``simulate(record, x0=None)``: ``{"t": …, OUTPUT: …}`` — the model driven by the record's
  inputs (``x0``: the initial-state rule; None: the fit's own where the record holds the
  outputs, else rest);
- ``validate(*records, window=(t0, t1), x0=None)``: a :class:`Validation` whose
  :attr:`Validation.records` are the validation records (:mod:`heli_id.solvers.validation_records`),
  one per record, as ``heli-id validate --json`` lists them;
- where linear, ``poles``, ``zeros`` and ``freqresp(w)``, and ``state_space()``: the
  continuous-time (A, B, C, D) about its operating point (the closed loop's plant,
  :mod:`heli_id.simulation.plants`).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.solvers.validation_records import ValidationRecord
from heli_id.io.params import ParameterSet, read_params
from heli_id.report.figures import Figure


def file_hashes(*paths) -> list[dict[str, str]]:
    """``{"path", "sha256"}`` of each file (the report's inputs)."""
    out = []
    for p in paths:
        with open(p, "rb") as fh:
            out.append({"path": str(p), "sha256": hashlib.sha256(fh.read()).hexdigest()})
    return out


@dataclass
class Validation:
    """A model on records it was not fitted to: the diagnostics ``--json`` prints (with
    ``validation``: one entry per record), figures, warnings, the inputs with their hashes,
    the command that reproduces it, notes; ``paired``: the figures come in pairs (each trace,
    then its error)."""

    diagnostics: dict[str, Any]
    figures: list[Figure]
    warnings: list[str]
    inputs: list[dict[str, str]]
    command: str
    notes: list[str] = field(default_factory=list)
    paired: bool = False

    @property
    def closed_loop(self) -> dict[str, dict[str, float]] | None:
        """In a closed loop (``--controller``): each model's fit % of every loop signal,
        the main model first; None open loop."""
        return self.diagnostics.get("fit_percent_by_model")

    @property
    def fit_percent(self) -> dict[str, float]:
        """Fit % per output: the main model's in a closed loop, else the first record's."""
        return self.closed_loop[next(iter(self.closed_loop))] if self.closed_loop else \
            self.diagnostics["fit_percent"]

    @property
    def records(self) -> list[ValidationRecord]:
        """The validation records, one per record (per run of a log), in order."""
        return [ValidationRecord.from_json(r) for r in self.diagnostics.get("validation") or []]

    def document(self):
        from heli_id.report.document import validation_document

        return validation_document(self.diagnostics, self.figures, self.warnings, self.notes,
                                   self.inputs, self.command, 2 if self.paired else 3)


def _records_of(g) -> list:
    """A log's path as its records; a record (or signals by name) as it is."""
    if isinstance(g, (str, os.PathLike)):
        from heli_id.io.load import load_records

        return list(load_records(os.fspath(g)))
    return [g]


def as_records(given) -> list:
    """The records of ``validate(*records)``: each argument a record, a log's path or a
    sequence of them (``validate(r)``, ``validate(r1, r2)``, ``validate([r1, r2])`` and
    ``validate("log.csv")`` alike)."""
    out = []
    for g in given:
        for x in (g if isinstance(g, (list, tuple)) else [g]):
            out.extend(_records_of(x))
    if not out:
        raise InputError("validate: no record given")
    return out


def one_record(given, where: str):
    """The one record of ``simulate(record)``: a record, or a log's path holding one run."""
    recs = _records_of(given)
    if len(recs) != 1:
        runs = ", ".join(str(r.run or r.label) for r in recs)
        raise InputError(f"{where}: {os.fspath(given)} holds {len(recs)} runs ({runs}): "
                         "give one record")
    return recs[0]


def windowed(records, t_start: float | None, t_end: float | None) -> list:
    """Each record cut to [t_start, t_end] (records without time as they are)."""
    return [r.window(t_start, t_end) if "t" in r.columns else r for r in records]


def parameters_unit(prefix: str) -> str:
    """The ``unit`` of a matrix whose entries are parameters of different units (a
    polynomial's coefficients ``den_1`` 1/s, ``den_2`` 1/s^2, …): it points to them."""
    return f"see the {prefix}* parameters"


def _written_step(x: float) -> float:
    """The place of the last digit ``x`` is written with (its shortest repr: 0.587 -> 0.001)."""
    from decimal import Decimal

    return 10.0 ** Decimal(repr(float(x))).as_tuple().exponent


def as_written(p: float, v: float) -> bool:
    """Whether two numbers agree within the rounding of the digits either is written with."""
    p, v = float(p), float(v)
    return abs(p - v) <= 0.5 * max(_written_step(p), _written_step(v)) + 1e-12 * abs(p)


def check_repeated(path: str, pairs) -> None:
    """The matrices a file repeats its parameters in agree with them, within the rounding of
    the digits either is written with; ``pairs``: (parameter, its value, matrix, the entry's
    index, the entry's value with the parameter's sign). One line naming both where they do
    not (a hand edit of one of them)."""
    for name, p, matrix, index, v in pairs:
        p, v = float(p), float(v)
        if not as_written(p, v):
            at = [int(i) for i in np.atleast_1d(index)]
            raise InputError(f"{path}: [parameters.{name}] = {p!r} and [matrices.{matrix}] "
                             f"entry {at} = {v!r} disagree: the matrix repeats the parameter "
                             "(correct one of them, or fit again)")


def finite_simulation(path: str, label: str, t, yhat) -> None:
    """Refuse a simulation that left the floating-point range (NaN or infinite: an unstable
    or absurd model, e.g. a coefficient of 1e140) in one line naming the file, the record,
    the output and the time it overflowed at; ``yhat``: output name -> samples."""
    t = np.asarray(t, float)
    for name, y in yhat.items():
        bad = ~np.isfinite(np.asarray(y, float))
        if bad.any():
            k = int(np.argmax(bad))
            at = f"t = {t[k]:.6g} s" if k < t.size else f"sample {k}"
            raise InputError(f"{path}: the model's simulation of {name} overflows on {label} at "
                             f"{at}: an unstable or absurd model")


def unstable_warning(path: str, poles, continuous: bool = True) -> list[str]:
    """The warning a validation gives of a model with a pole in the open right half-plane
    (outside the unit circle, discrete; an integrator is not one): it may be simulated
    while it stays finite, but says so."""
    p = np.asarray(poles, complex)
    bad = p[p.real > 0] if continuous else p[np.abs(p) > 1]
    if not bad.size:
        return []
    z = bad[np.argmax(bad.real if continuous else np.abs(bad))]
    where = (f"a pole at {z.real:.4g}{z.imag:+.4g}j 1/s" if continuous else
             f"a pole at z = {z.real:.4g}{z.imag:+.4g}j, |z| = {abs(z):.4g}")
    return [f"{path}: the model is unstable ({where}): its simulation grows without bound"]


def last_fit(params: ParameterSet, kinds: Sequence[str]) -> dict[str, Any] | None:
    """The last provenance entry of a fit of one of ``kinds``."""
    return next((p for p in reversed(params.provenance) if p.get("experiment") in kinds), None)


def source_path(params: ParameterSet) -> str:
    """The parameter file's path (every parameter of a file read alone names it)."""
    paths = sorted(set(params.sources.values()))
    if not paths:
        raise InputError("validate: the parameter file holds no parameters")
    return paths[0]


def as_params(source: str | os.PathLike | ParameterSet) -> tuple[ParameterSet, str]:
    """A parameter set and its file's path, from a path or an already read set."""
    if isinstance(source, ParameterSet):
        return source, source_path(source) if source.sources else "the parameter file"
    path = os.fspath(source)
    ps = read_params(path)
    if not ps.sources:
        ps.sources = {"": path}
    return ps, path


#: what ``--x0 data`` is for (the spec's grey-box rule), where a kind refuses it
DATA_X0 = ("data holds the measured states at their first values and estimates the rest: a "
           "grey-box model's states named as outputs, the CE150 model's angles; an ARX "
           "model starts from the record's first samples")


@dataclass(frozen=True, kw_only=True)
class StoredModel:
    """The typed model of one kind's parameter file (see the module's docstring)."""

    kind: ClassVar[str] = ""
    #: what the model is, in a sentence ("a transfer function")
    what: ClassVar[str] = "the model"
    #: the initial-state rules ``simulate`` and ``validate`` take
    x0_modes: ClassVar[tuple[str, ...]] = ("estimate", "fit", "zero")
    #: the rule an open-loop ``heli-id simulate`` starts from (where the kind has it; else
    #: the file's own)
    open_loop_x0: ClassVar[str] = "zero"
    #: whether the CE150 model's options (--setup, --noise, --typical, …) apply
    ce150_options: ClassVar[bool] = False
    #: whether its poles are s's (continuous time), else z's (a kind in discrete time says so)
    continuous: ClassVar[bool] = True

    path: str
    params: ParameterSet
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    x0: str = "estimate"              # the fit's own initial-state rule

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if not cls.kind:
            raise TypeError(f"{cls.__name__}: a stored model names its kind")
        sim = cls.__dict__.get("simulate")
        if sim is not None:              # every kind's simulate takes a record or its path
            @functools.wraps(sim)
            def simulate(self, record, *args, **kwargs):
                return sim(self, one_record(record, "simulate"), *args, **kwargs)
            cls.simulate = simulate
        val = cls.__dict__.get("validate")
        if val is not None:              # and its validate scores the fit's own window
            @functools.wraps(val)
            def validate(self, *records, window=None, **kwargs):
                own = fit_window(self) if window is None else None
                try:
                    out = val(self, *records, window=own or window or (None, None), **kwargs)
                except InputError as e:          # a record the window leaves nothing of
                    if not own or not any(o in str(e) for o in ("--t-start", "--t-end")):
                        raise
                    raise InputError(f"{e} (the fit's own window, which validate scores by "
                                     "default: --t-start/--t-end, or window=(t0, t1) in "
                                     "Python, for another)") from None
                if own:
                    out.notes.append("window: the fit's own, t = " + " … ".join(
                        word if v is None else f"{v:g} s" for v, word in zip(own, (
                            "start", "end"))) + " (as fit --validate scores a record by "
                        "default; --t-start/--t-end to choose another)")
                return out
            sig = inspect.signature(val)
            validate.__signature__ = sig.replace(parameters=[
                p.replace(default=None) if p.name == "window" else p
                for p in sig.parameters.values()])
            cls.validate = validate

    # ------------------------------------------------------------------ the file
    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "StoredModel":
        """The model of a parameter file (a path or a read :class:`ParameterSet`);
        ``model``: a model file or bundled name where the kind takes one (grey-box, rig)."""
        raise NotImplementedError

    def to_params(self, path: str | os.PathLike | None = None) -> ParameterSet:
        """The parameter file's content (written to ``path`` when given, as ``-o`` writes
        it: atomically, never over an input)."""
        if path is not None:
            from heli_id.io.atomic import check_outputs

            check_outputs([("path", os.fspath(path))], [self.path], {"path": (".toml",)})
            self.params.write(os.fspath(path))
        return self.params

    # ------------------------------------------------------------------ behaviour
    def x0_mode(self, x0: str | None) -> str:
        """``x0`` checked against the kind's rules (None: the fit's own)."""
        mode = x0 or self.x0
        if mode not in self.x0_modes:
            modes = list(self.x0_modes)
            said = (", ".join(modes[:-1]) + " or " if len(modes) > 1 else "") + modes[-1]
            if mode == "data":
                raise InputError(f"validate: --x0 data: the states of {self.what} are not "
                                 f"signals a record measures ({DATA_X0}): give --x0 {said}")
            raise InputError(f"validate: --x0 {mode}: {self.what} starts from {said}")
        return mode

    def units(self) -> dict[str, str]:
        """The units the file records of its signals and states (name -> unit)."""
        return {}

    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = "") -> Validation:
        raise NotImplementedError

    def simulate_x0(self, record, x0: str | None) -> str:
        """The rule ``simulate`` uses: ``x0``, else the fit's own when the record holds every
        output (an estimated state needs them), else rest."""
        if x0:
            return self.x0_mode(x0)
        if all(record.has(o) for o in self.outputs):
            return self.x0_mode(None)
        return "zero"


def fit_window(stored: "StoredModel") -> tuple[float | None, float | None] | None:
    """The window a model fit's file was fitted on (its --t-start/--t-end), which ``fit
    --validate`` scores a validation record over by default: a stored model's ``validate``
    (``heli-id validate``, ``api.validate``, ``api.load(F).validate``) does the same, so that
    they list the same records. None for a rig's file or a fit of whole records."""
    if stored.kind == "rig":
        return None
    opts = (last_fit(stored.params, (stored.kind,)) or {}).get("options") or {}
    win = tuple(opts.get(k) for k in ("t_start", "t_end"))
    if all(v is None for v in win) or not all(v is None or isinstance(v, (int, float))
                                              for v in win):
        return None
    return win


def estimation_fit(params: ParameterSet, kinds: Sequence[str]):
    """The fit % the parameter file's fit reached on its estimation record (a number, or
    keyed by output), None where it records none: its simulation's, where the fit's own is
    of predictions (``fit ss --criterion pem``: ``fit_percent_simulation``), so that a
    validation's simulation is compared with a simulation."""
    prov = last_fit(params, kinds) or {}
    d = prov.get("diagnostics") or {}
    est = d.get("fit_percent_simulation", d.get("fit_percent"))
    return est if isinstance(est, (int, float, dict)) else None


def records_validation(model: StoredModel, records, recs: list[ValidationRecord],
                       figures: list, command: str = "") -> Validation:
    """The :class:`Validation` of a linear or block model's validation records: the
    diagnostics ``heli-id validate --json`` prints, and a warning per record that the model
    does not carry over to (against its estimation fit)."""
    from heli_id.solvers.validation_records import VALIDATE_HINT, carry_over_warnings
    from heli_id.io.plain import json_safe

    est = estimation_fit(model.params, (model.kind,))
    warns = carry_over_warnings(est, recs, hint=VALIDATE_HINT, windows="--t-start/--t-end")
    warns = unstable_warning(model.path, model.poles, model.continuous) + warns
    diags: dict[str, Any] = {"kind": model.kind, "validation": [r.to_json() for r in recs]}
    if recs:
        one = model.outputs[0] if len(model.outputs) == 1 else ""
        diags["fit_percent"], diags["rmse"] = (
            {(k or one): v for k, v in recs[0].by_output(what).items()}
            for what in ("fit_percent", "rmse"))
        diags["x0"] = recs[0].x0
    data = list(dict.fromkeys(r.path for r in records))
    return Validation(json_safe(diags), list(figures), warns, file_hashes(model.path, *data),
                      command, [f"a fit {model.kind} parameter file; initial state: "
                                f"{recs[0].x0}"] if recs else [])
