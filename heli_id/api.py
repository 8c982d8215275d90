"""The Python interface of heli-id, for notebooks and scripts: one function per command
family, returning the results the command line writes.

Keyword names are the command line's options with ``-`` turned into ``_`` (``--t-start`` is
``t_start``, ``--set KEY=VALUE`` is ``set={"KEY": VALUE}``); a keyword a command does not
know is refused with :class:`TypeError`, as a misspelt option is. Files are written only
when asked for (:meth:`Fit.to_params`, :meth:`Fit.report`, :meth:`Simulation.to_csv`, ...).

Examples
--------
>>> from heli_id import api
>>> cal = api.fit("sensor-calibration", "datasets/ce150-a/calibration.csv")
>>> cal.values["k_elev"], cal.stderr["k_elev"]                       # doctest: +SKIP
>>> cal.to_params("cal.toml")                                         # doctest: +SKIP
>>> grav = api.fit("gravity-torque", "datasets/ce150-a/gravity_torque.csv",
...                params="cal.toml")                                 # doctest: +SKIP
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from heli_id import experiments
from heli_id.io.outcome import Outcome

PathLike = str | os.PathLike
Paths = PathLike | Sequence[PathLike]

#: keywords of :func:`fit` beside the experiment's own options (the shared ``fit`` options)
FIT_KEYWORDS = ("params", "set", "init", "run", "columns", "var", "rig")


def _paths(p: Paths | None) -> list[str]:
    if p is None:
        return []
    if isinstance(p, (str, os.PathLike)):
        return [os.fspath(p)]
    return [os.fspath(x) for x in p]


def _refuse_unknown(where: str, given: Mapping[str, Any], known) -> None:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument"
                        f"{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                        f"(it takes {', '.join(sorted(known))})")


class Covariance(NamedTuple):
    """A covariance matrix with the names of its rows and columns."""

    names: list[str]
    matrix: np.ndarray


@dataclass(frozen=True)
class Fit:
    """The result of one ``fit`` run: what ``-o``, ``--json`` and ``--report`` write.

    Attributes
    ----------
    outcome : heli_id.io.outcome.Outcome
        The run end to end (result, parameter set, records, provenance).
    """

    outcome: Outcome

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
        used and the provenance. An input's path is refused."""
        from heli_id.workflows.runner import refuse_overwriting

        refuse_overwriting([path], [r.path for r in self.outcome.records])
        self.outcome.params.write(os.fspath(path))

    def figures(self, draw: bool = True) -> list:
        """The fit's figures, computed now (cost profiles included): matplotlib figures when
        ``draw`` (the caller closes them), else the figures as plain data."""
        figs = self.outcome.figures()
        if not draw:
            return figs
        from heli_id.report.pdf import draw_figures

        return draw_figures(figs)

    def report(self, path: PathLike) -> None:
        """Write the PDF report (``--report``)."""
        from heli_id.report.pdf import write_report
        from heli_id.workflows.runner import refuse_overwriting

        refuse_overwriting([path], [r.path for r in self.outcome.records])
        write_report(self.outcome.document(self.outcome.figures()), path)


def run_fit(experiment: str, data: Paths, *, params: Paths | None = None,
            set: Mapping[str, Any] | None = None, init: Mapping[str, float] | None = None,
            options: Mapping[str, Any] | None = None, run: str | Sequence[str] | None = None,
            columns: str | None = None, var: str | None = None, rig: str | None = None,
            command: str | None = None, outputs: Sequence[PathLike | None] = ()) -> Fit:
    """:func:`fit` with the experiment's options as one mapping, in the library's form
    (repeatable ones joined by commas), the command line that reproduces the run, and the
    paths the caller will write (refused when they name an input). The command line calls
    this."""
    from heli_id.workflows.runner import run_experiment

    runs = [run] if isinstance(run, str) else list(run or [])
    return Fit(run_experiment(experiment, _paths(data), params=_paths(params),
                              sets=dict(set or {}), init=dict(init or {}),
                              options=dict(options or {}), run=runs, rig=rig,
                              command=command, outputs=list(outputs), columns=columns,
                              var=var))


def option_names(experiment: str) -> list[str]:
    """The keywords :func:`fit` takes for ``experiment``: the shared ones and its own."""
    return list(FIT_KEYWORDS) + [o.name for o in experiments.get(experiment).all_options()]


def fit(experiment: str, data: Paths, params: Paths | None = None, **options) -> Fit:
    """Identify parameters with one experiment, as ``heli-id fit EXPERIMENT DATA...``.

    Parameters
    ----------
    experiment : str
        The experiment's name (``heli-id fit --help`` lists them), e.g. ``"gravity-torque"``.
    data : path or sequence of paths
        The logs (CSV, HDF5 or MATLAB ``.mat``).
    params : path or sequence of paths, optional
        Upstream parameter files (``--params``; later files win).
    **options
        ``set`` (dict: ``--set``), ``init`` (dict: ``--init``), ``run`` (``--run``: str or
        list), ``columns``, ``var``, ``rig``, and the experiment's own options named as on
        the command line with ``-`` → ``_`` (``t_start``, ``input``, ``poles``, ...);
        repeatable ones (``input``, ``output``, ``fix``) take a str or a list of str.

    Returns
    -------
    Fit
        ``.values``, ``.stderr``, ``.covariance``, ``.diagnostics``, ``.to_params(path)``,
        ``.report(path)``, ``.figures()``.

    Raises
    ------
    TypeError
        A keyword the experiment does not take.
    heli_id.errors.InputError, heli_id.errors.FitError
        Refused input, failed fit (the command line's exit status 1).
    """
    if experiment not in experiments.REGISTRY:
        from heli_id.errors import InputError, close_matches

        near = close_matches(experiment, experiments.names(), n=1)
        raise InputError(f"unknown experiment '{experiment}'" +
                         (f"; did you mean '{near[0]}'?" if near else ""))
    _refuse_unknown(f"fit({experiment!r})", options, option_names(experiment))
    shared = {k: options.pop(k) for k in FIT_KEYWORDS if k in options}
    repeatable = {o.name for o in experiments.get(experiment).all_options() if o.repeatable}
    for k in repeatable & set(options):
        v = options[k]
        options[k] = v if isinstance(v, str) or v is None else ",".join(v)
    options = {k: v for k, v in options.items() if v is not None}
    return run_fit(experiment, data, params=params, options=options, **shared)


def fit_tf(data: Paths, params: Paths | None = None, **options) -> Fit:
    """A continuous-time transfer function by output error (``heli-id fit tf``): keywords
    ``input``, ``output``, ``poles``, ``zeros``, ``x0``, ``delay``, ``t_start``, ... as
    :func:`fit` takes them. Returns a :class:`Fit`."""
    return fit("tf", data, params, **options)


def fit_hw(data: Paths, params: Paths | None = None, **options) -> Fit:
    """A Hammerstein–Wiener model by output error (``heli-id fit hw``): keywords ``input``,
    ``output``, ``poles``, ``zeros``, ``input_nonlinearity``, ``output_nonlinearity``,
    ``delay``, ``x0``, ``time``, ``validate``, ... as :func:`fit` takes them. Returns a
    :class:`Fit`; the typed model of its file: ``heli_id.kinds.hw.model.HWModel.from_params``."""
    return fit("hw", data, params, **options)


def fit_greybox(data: Paths, params: Paths | None = None, **options) -> Fit:
    """A grey-box model file (or a bundled model) fitted by output error (``heli-id fit
    greybox``): keywords ``model``, ``x0``, ``fix``, ``weights``, ``shooting``, ``horizon``,
    ... as :func:`fit` takes them. Returns a :class:`Fit`."""
    return fit("greybox", data, params, **options)


# ------------------------------------------------------------------ validate, simulate
@dataclass(frozen=True)
class Validation:
    """The result of ``heli-id validate``: fit % per signal, residual tests, plots."""

    validation: Any          # heli_id.workflows.validate.Validation

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self.validation.diagnostics

    @property
    def fit_percent(self) -> dict:
        d = self.diagnostics
        return d.get("fit_percent_by_model") or d["fit_percent"]

    @property
    def warnings(self) -> list[str]:
        return list(self.validation.warnings)

    def figures(self, draw: bool = True) -> list:
        """The comparison figures: matplotlib figures when ``draw``, else plain data."""
        figs = list(self.validation.figures)
        if not draw:
            return figs
        from heli_id.report.pdf import draw_figures

        return draw_figures(figs)

    def report(self, path: PathLike) -> None:
        """Write the PDF (``--report``)."""
        from heli_id.report.pdf import write_report

        write_report(self.validation.document(), path)


def validate(rig: PathLike, data: PathLike, *, controller: PathLike | None = None,
             linear: bool = False, model: str | None = None, x0: str | None = None,
             t_start: float | None = None, t_end: float | None = None,
             compare: Sequence[PathLike] = (), resample: bool = False, setup: str = "auto",
             columns: str | None = None, var: str | None = None,
             typical: bool = False, command: str | None = None) -> Validation:
    """Compare an identified model with a record it was not fitted to (``heli-id validate``).

    Parameters
    ----------
    rig : path
        The identified parameters (a merged CE150 file, or a ``fit greybox`` file with
        ``model``).
    data : path
        The record.
    controller : path, optional
        The log's controller file: compare in closed loop on the logged references.
    linear, compare, resample
        Closed loop: also the linearised model, fit tf/arx parameter files, the log put on
        the controller's sample time.
    model : str, optional
        A model file or bundled model name; ``x0`` its initial states (open loop).
    t_start, t_end : float, optional
        The window [s]. ``setup``, ``typical``, ``columns``, ``var``: as on the command line.

    Returns
    -------
    Validation
        ``.fit_percent``, ``.diagnostics``, ``.figures()``, ``.report(path)``.
    """
    from heli_id.workflows import validate as validation

    if x0 and (controller or not model and _kind_of(os.fspath(rig)) != "hw"):
        raise TypeError("x0 goes with model in open loop")
    if (linear or compare) and not controller:
        raise TypeError("linear and compare compare closed loops: give controller")
    window = (t_start, t_end)
    rig, data = os.fspath(rig), os.fspath(data)
    if controller:
        out = validation.validate_closed_loop(rig, data, os.fspath(controller), linear=linear,
                                              compare=_paths(compare), resample=resample,
                                              typical=typical, command=command or "",
                                              columns=columns, var=var, model=model,
                                              window=window)
    elif model:
        out = validation.validate_model(rig, data, model, x0=x0, command=command or "",
                                        columns=columns, var=var, window=window)
    elif _kind_of(rig) == "hw":
        from heli_id.workflows.validate_models import validate_file

        out = validate_file(rig, [data], t_start=t_start, t_end=t_end, x0=x0, columns=columns,
                            var=var, command=command or "")
    else:
        out = validation.validate(rig, data, setup=setup, typical=typical,
                                  command=command or "", columns=columns, var=var,
                                  window=window)
    return Validation(out)


@dataclass(frozen=True)
class Simulation:
    """Simulated signals (``heli-id simulate``): name -> samples, ``t`` first."""

    columns: dict[str, np.ndarray]
    meta: dict[str, Any]

    def to_csv(self, path: PathLike) -> None:
        """Write them as the command's ``-o`` CSV."""
        from heli_id.io.csv import write_csv

        write_csv(path, self.columns, self.meta)


def simulate(rig: PathLike, inputs: PathLike, *, controller: PathLike | None = None,
             model: str | None = None, resample: bool = False, setup: str = "standard",
             noise: bool = False, seed: int = 0, from_equilibrium: bool = False,
             columns: str | None = None, var: str | None = None,
             typical: bool = False) -> Simulation:
    """Simulate an identified model (``heli-id simulate``).

    Parameters
    ----------
    rig : path
        The identified parameters.
    inputs : path
        Inputs (t, u1[, u2]; with ``model`` the model's inputs), or with ``controller`` the
        references of the closed loop.
    controller, model, resample, setup, noise, seed, from_equilibrium, columns, var, typical
        As the command line's options.

    Returns
    -------
    Simulation
        ``.columns`` (name -> samples), ``.to_csv(path)``.
    """
    rig, inputs = os.fspath(rig), os.fspath(inputs)
    if controller:
        from heli_id.workflows.simulate import closed_loop_file

        out = closed_loop_file(rig, inputs, os.fspath(controller), typical=typical,
                               resample=resample, columns=columns, var=var, model=model)
        meta = {"source": f"heli-id simulate {rig} {inputs} --controller {controller}"
                + (f" --model {model}" if model else "")}
    elif model:
        from heli_id.workflows.simulate import model_file_open_loop

        out = model_file_open_loop(rig, inputs, model, columns=columns, var=var)
        meta = {"source": f"heli-id simulate {rig} {inputs} --model {model}"}
    elif (kind_out := _stored_model(rig, inputs, columns, var)) is not None:
        out, meta = kind_out, {"source": f"heli-id simulate {rig} {inputs}"}
    else:
        from heli_id.models import rig as rigmodel

        m = rigmodel.load_rig(rig, setup, typical, "pass typical=True")
        out = rigmodel.simulate_file(m, inputs, noise=noise, seed=seed,
                                     from_equilibrium=from_equilibrium, columns=columns, var=var)
        meta = {"source": f"heli-id simulate {rig} {inputs}", "setup": setup, "noise": noise}
    return Simulation(out, meta)


def _kind_of(path: str) -> str:
    from heli_id.io.params import read_params
    from heli_id.workflows.validate_models import file_kind

    return file_kind(read_params(path))


def _stored_model(rig, inputs, columns, var):
    from heli_id.workflows.simulate import stored_model_open_loop

    return stored_model_open_loop(rig, inputs, columns=columns, var=var)


@dataclass(frozen=True)
class LinearModel:
    """A rig's model linearised at a setpoint (``heli-id model linearize``): the ``--json``
    object as :attr:`data` (A, B, C, D, poles, transfer functions, couplings)."""

    data: dict[str, Any]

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
        rigmodel.save_mat(d, os.fspath(path))


def linearize(rig: PathLike, *, elev: float | None = None, u1: float | None = None,
              setup: str = "standard", typical: bool = False) -> LinearModel:
    """Linearise a rig's model (``heli-id model linearize``): the CE150 at a setpoint, a
    Quanser parameter file at hover.

    Parameters
    ----------
    rig : path
        The identified parameters (a merged CE150 file, or a Quanser one).
    elev : float, optional
        CE150: the setpoint's elevation [rad] (or give ``u1``).
    u1 : float, optional
        CE150: the setpoint's main-rotor command [MU] (default 0.5 when neither is given).
    setup : str
        CE150 configuration: ``standard``, ``azimuth-fixed`` or ``elevation-fixed``.
    typical : bool
        Fill parameters the file lacks with the manual's typical values.

    Returns
    -------
    LinearModel
        ``.data`` (the ``--json`` object), ``.poles``, ``.to_mat(path)``.
    """
    from heli_id.models import rig as rigmodel

    rig = os.fspath(rig)
    if rigmodel.rig_kind(rig) == "quanser":
        if elev is not None or u1 is not None:
            raise TypeError("the Quanser helicopter is linearised at hover (no elev or u1)")
        return LinearModel(rigmodel.linearize_quanser(rig))
    if elev is not None and u1 is not None:
        raise TypeError("give elev or u1, not both")
    m = rigmodel.load_rig(rig, setup, typical, "pass typical=True")
    return LinearModel(rigmodel.linearize(m, elev=elev, u1=u1))


__all__ = ["Covariance", "Fit", "LinearModel", "Simulation", "Validation", "fit", "fit_greybox",
           "fit_hw", "fit_tf", "linearize", "option_names", "run_fit", "simulate", "validate"]
