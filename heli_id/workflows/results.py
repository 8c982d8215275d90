"""What the Python interface (:mod:`heli_id.api`) returns: one result class per command
family, each with the writers of what the command writes. Every writer takes its path through
the command line's own output check (:func:`checked_output`): not an input, the writer's
ending, a writable folder, never through a symlink in an output folder."""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple, Sequence

import numpy as np

from heli_id.experiments.outcome import Outcome

PathLike = str | os.PathLike


#: the endings each writer's format takes, as the command line's options check them
WRITERS = {"to_params": (".toml",), "report": (".pdf",), "to_csv": (".csv",),
           "to_mat": (".mat",), "convert": (".csv", ".h5", ".hdf5")}


def checked_output(writer: str, path: PathLike, inputs: Sequence[PathLike | None]) -> str:
    """The one output check of every writer here, the command line's
    (:func:`heli_id.io.atomic.check_outputs`): not an input, the writer's ending, a writable
    folder, not a folder or a read-only file."""
    from heli_id.io.atomic import check_outputs

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{writer}(): path must be a str or os.PathLike, not "
                        f"{type(path).__name__}")
    label = f"{writer}()"
    check_outputs([(label, path)], [os.fspath(i) for i in inputs if i], {label: WRITERS[writer]})
    return os.fspath(path)


def _fit_inputs(outcome: Outcome) -> list[str]:
    """Every file the fit read (data, --params, attached records, model files), as the
    command line refuses them for -o and --report."""
    return list(outcome.inputs) + [r.path for r in outcome.records]


class Covariance(NamedTuple):
    """A covariance matrix with the names of its rows and columns."""

    names: list[str]
    matrix: np.ndarray


@dataclass(frozen=True)
class Fit:
    """The result of one ``fit`` run: what ``-o``, ``--json`` and ``--report`` write.

    Attributes
    ----------
    outcome : heli_id.experiments.outcome.Outcome
        The run end to end (result, parameter set, records, provenance).
    reproduce : str
        The ``heli-id fit`` command line the API call is, without outputs: each writer
        records it with its own ``-o`` or ``--report`` as the command that reproduces its file
        ("": the command recorded is the command line's own).
    """

    outcome: Outcome
    reproduce: str = ""

    def _writing(self, flag: str, path: str) -> Outcome:
        """The outcome whose recorded command (the API's) writes ``path`` as ``flag``."""
        if not self.reproduce:
            return self.outcome
        import shlex

        command = f"{self.reproduce} {flag} {shlex.quote(path)}"
        prov = [{**p, "command": command} if p.get("command") == self.reproduce else p
                for p in self.outcome.params.provenance]
        return replace(self.outcome, provenance={**self.outcome.provenance, "command": command},
                       params=replace(self.outcome.params, provenance=prov))

    @property
    def experiment(self) -> str:
        return self.outcome.experiment

    @property
    def parameters(self) -> dict:
        """Identified parameters: name -> :class:`heli_id.io.params.Parameter` (value, unit,
        stderr)."""
        return dict(self.outcome.result.parameters)

    @property
    def values(self) -> dict[str, float]:
        """name -> value, in the unit of :attr:`units`."""
        return {k: p.value for k, p in self.outcome.result.parameters.items()}

    @property
    def stderr(self) -> dict[str, float | None]:
        """name -> standard error (None where the experiment gives none)."""
        return {k: p.stderr for k, p in self.outcome.result.parameters.items()}

    @property
    def units(self) -> dict[str, str]:
        return {k: p.unit for k, p in self.outcome.result.parameters.items()}

    @property
    def covariance(self) -> Covariance:
        """The covariance of the identified parameters that the fit correlates: ρ_ij·se_i·se_j
        from the diagnostics' correlation matrix and the published standard errors (only
        the variances where the experiment reports no correlation)."""
        params = self.outcome.result.parameters
        corr = self.diagnostics.get("correlation") or {}
        names = [n for n in corr.get("names", []) if n in params]
        if names:
            idx = [corr["names"].index(n) for n in names]
            C = np.asarray(corr["matrix"], float)[np.ix_(idx, idx)]
        else:
            names = [k for k, p in params.items() if p.stderr is not None]
            C = np.eye(len(names))
        se = np.array([params[n].stderr if params[n].stderr is not None else np.nan
                       for n in names], float)
        return Covariance(names, C * np.outer(se, se))

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self.outcome.result.diagnostics

    @property
    def warnings(self) -> list[str]:
        return list(self.outcome.result.warnings)

    @property
    def notes(self) -> list[str]:
        return list(self.outcome.result.notes)

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` object (``interface.md``)."""
        from heli_id.workflows.runner import json_document

        return json_document(self.outcome)

    def to_params(self, path: PathLike) -> None:
        """Write the parameter file (``-o``): the identified parameters with the upstream ones
        used and the provenance. An input's path is refused, as any name not ending in .toml,
        and a table experiment's (``fit frf``: :meth:`to_table`), as the command refuses it."""
        from heli_id import experiments
        from heli_id.errors import InputError

        path = checked_output("to_params", path, _fit_inputs(self.outcome))
        if getattr(experiments.get(self.experiment), "csv_output", False):
            raise InputError(f"to_params() {path}: fit {self.experiment} writes its frequency "
                             "response as a CSV table: use to_table() with a name ending in "
                             ".csv (it writes no parameter file; nothing was written)")
        self._writing("-o", path).params.write(path)

    def figures(self, draw: bool = True) -> list:
        """The fit's figures, computed now (cost profiles included): matplotlib figures when
        ``draw`` (closed in pyplot already: nothing stays open), else the figures as plain data."""
        figs = self.outcome.figures()
        if not draw:
            return figs
        from heli_id.report.pdf import draw_figures

        return draw_figures(figs)

    def to_table(self, path: PathLike) -> None:
        """Write a table experiment's result as the command's ``-o`` CSV (``fit frf``: the
        frequency response with its standard errors and coherence)."""
        from heli_id.io.csv import write_csv
        from heli_id.kinds.frf.experiment import table

        if self.experiment != "frf":
            raise TypeError(f"to_table(): fit {self.experiment} writes a parameter file "
                            "(to_params)")
        cols, meta = table(self.outcome.result)
        write_csv(checked_output("to_csv", path, _fit_inputs(self.outcome)), cols, meta)

    def report(self, path: PathLike) -> None:
        """Write the PDF report (``--report``)."""
        from heli_id.report.pdf import write_report

        path = checked_output("report", path, _fit_inputs(self.outcome))
        outcome = self._writing("--report", path)
        write_report(outcome.document(outcome.figures()), path)


@dataclass(frozen=True)
class Validation:
    """The result of ``heli-id validate``: one validation record per record (``.records``,
    each with ``.fit_percent``), residual tests, plots."""

    validation: Any          # heli_id.kinds.base.Validation
    inputs: tuple[str, ...] = ()      # the files it read (never written over)

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self.validation.diagnostics

    @property
    def records(self) -> list:
        """The validation records (:class:`heli_id.solvers.validation_records.ValidationRecord`),
        as ``heli-id validate --json`` lists them in ``diagnostics.validation``."""
        return self.validation.records

    @property
    def fit_percent(self) -> dict:
        """Fit % per output: of each model in a closed loop, else of the first record."""
        return self.validation.closed_loop or self.validation.fit_percent

    @property
    def warnings(self) -> list[str]:
        return list(self.validation.warnings)

    @property
    def notes(self) -> list[str]:
        return list(self.validation.notes)

    def figures(self, draw: bool = True) -> list:
        """The comparison figures: matplotlib figures when ``draw``, else plain data."""
        figs = list(self.validation.figures)
        if not draw:
            return figs
        from heli_id.report.pdf import draw_figures

        return draw_figures(figs)

    def report(self, path: PathLike) -> None:
        """Write the PDF (``--report``): never over an input."""
        from heli_id.report.pdf import write_report

        write_report(self.validation.document(), checked_output("report", path, self.inputs))


@dataclass(frozen=True)
class Simulation:
    """Simulated signals (``heli-id simulate``): name -> samples, ``t`` first, for every
    kind keyed by the signal's name alone (``t``, ``u1``, ``y_elev``, a state); ``units``:
    name -> unit."""

    columns: dict[str, np.ndarray]
    meta: dict[str, Any]
    inputs: tuple[str, ...] = ()      # the files it read (never written over)
    units: dict[str, str] = field(default_factory=dict)

    def to_csv(self, path: PathLike) -> None:
        """Write them as the command's ``-o`` CSV (a .csv path that names no input), every
        column's header ``name [unit]``."""
        from heli_id.io.csv import write_csv

        cols = {f"{k} [{self.units.get(k) or '1'}]": v for k, v in self.columns.items()}
        write_csv(checked_output("to_csv", path, self.inputs), cols, self.meta)


@dataclass(frozen=True)
class LinearModel:
    """A rig's model linearised at a setpoint (``heli-id model linearize``): the ``--json``
    object as :attr:`data` (A, B, C, D, poles, transfer functions, couplings)."""

    data: dict[str, Any]
    inputs: tuple[str, ...] = ()      # the files it read (never written over)
    typical: str = ""                 # what --typical filled in ("" when nothing)

    @property
    def poles(self) -> np.ndarray:
        return np.array([complex(re, im) for re, im in self.data["poles"]])

    def to_mat(self, path: PathLike) -> None:
        """Write it as a MATLAB .mat file (``-o``)."""
        from heli_id.models import rig as rigmodel

        d = self.data
        if "gains" in d and "v_f" in d.get("setpoint", {}):
            d = {**d, "setpoint": {"elev": 0.0, "u1": d["setpoint"]["v_f"],
                                   "u2": d["setpoint"]["v_b"]}}
        rigmodel.save_mat(d, checked_output("to_mat", path, self.inputs))

    def report(self, path: PathLike, *, frf: PathLike | None = None,
               command: str = "") -> list[str]:
        """The Bode plot of every channel (CE150), with a measured frequency response (the
        CSV of ``fit frf``) over its channel: the notes the comparison gives."""
        from heli_id.errors import InputError
        from heli_id.report import write_report
        from heli_id.workflows.linearize import linear_document

        if "gains" in self.data:
            raise InputError("the Quanser linearisation has no report yet (the report draws "
                             "the CE150's channels)")
        inputs = self.inputs + ((os.fspath(frf),) if frf else ())
        out = checked_output("report", path, inputs)
        doc, notes = linear_document(self.data, command, os.fspath(frf) if frf else None)
        write_report(doc, out)
        return notes


@dataclass(frozen=True)
class Parameters:
    """Parameter files merged (``heli-id params merge``): later values win, provenance kept."""

    params: Any                       # heli_id.io.params.ParameterSet
    inputs: tuple[str, ...] = ()

    def to_params(self, path: PathLike) -> None:
        """Write the merged file (``-o``)."""
        self.params.write(checked_output("to_params", path, self.inputs))


@dataclass(frozen=True)
class Joined:
    """Logs joined on one time vector (``heli-id convert``): columns, metadata, the records
    they came from, and what was left out (one line each)."""

    columns: dict[str, np.ndarray]
    meta: dict[str, Any]
    records: list
    left_out: list[str]
    inputs: tuple[str, ...] = ()

    def write(self, path: PathLike) -> None:
        """Write the record (``-o``: .csv, .h5 or .hdf5)."""
        from heli_id.io.convert import write

        write(checked_output("convert", path, self.inputs), self.columns, self.meta)


@dataclass(frozen=True)
class Signal:
    """An identification input (``heli-id excite``): t, the signal in ``column``, metadata."""

    t: np.ndarray
    u: np.ndarray
    column: str
    kind: str                         # prbs, multisine
    meta: dict[str, Any]

    def to_csv(self, path: PathLike) -> None:
        from heli_id.io.csv import write_csv

        write_csv(checked_output("to_csv", path, ()), {"t": self.t, self.column: self.u},
                  self.meta)

    def report(self, path: PathLike, command: str = "") -> None:
        """Its spectrum and time trace (``--report``)."""
        from heli_id.report import write_report
        from heli_id.simulation.excitation import signal_document

        write_report(signal_document(self.t, self.u, self.column, self.kind, self.meta,
                                     command), checked_output("report", path, ()))


@dataclass(frozen=True)
class Sampling:
    """The manual's sampling-period rules per channel (``heli-id sampling``): ``summary``
    holds the setpoint, the rules and the recommended Ts."""

    rig: Any                          # heli_id.models.rig.RigModel
    analysis: Any

    @property
    def summary(self) -> dict[str, Any]:
        return self.analysis.summary

    def report(self, path: PathLike, command: str = "") -> None:
        from heli_id.models.rig import sampling_document
        from heli_id.report import write_report

        write_report(sampling_document(self.rig, self.analysis, command),
                     checked_output("report", path, (self.rig.path,)))
