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
from typing import Any, Mapping, Sequence

import numpy as np

from heli_id import experiments
from heli_id.experiments.outcome import Outcome  # noqa: F401 (Fit.outcome's type)
from heli_id.workflows.results import (Covariance, Fit, Joined, LinearModel,  # noqa: F401
                                      Parameters, Sampling, Signal, Simulation, Validation,
                                      checked_output)

PathLike = str | os.PathLike
Paths = PathLike | Sequence[PathLike]

#: keywords of :func:`fit` beside the experiment's own options (the shared ``fit`` options)
FIT_KEYWORDS = ("params", "set", "init", "run", "columns", "var", "rig")


def _paths(p: Paths | None, keyword: str = "data") -> list[str]:
    if p is None:
        return []
    if isinstance(p, (str, os.PathLike)):
        return [os.fspath(p)]
    if not isinstance(p, (list, tuple)) or not all(isinstance(x, (str, os.PathLike)) for x in p):
        raise TypeError(f"{keyword} must be a path (str or os.PathLike) or a list of paths, not "
                        f"{type(p).__name__}")
    return [os.fspath(x) for x in p]


_SHARED_TYPES = {"set": (Mapping,), "init": (Mapping,), "run": (str, list, tuple),
                 "columns": (str,), "var": (str,), "rig": (str,)}


def _type_ok(value: Any, kind: type) -> bool:
    if kind is bool:
        return isinstance(value, (bool, np.bool_))
    if kind in (int, float):
        ok = (int, np.integer) if kind is int else (int, float, np.integer, np.floating)
        return isinstance(value, ok) and not isinstance(value, (bool, np.bool_))
    if kind is str:                  # '--delay 0.05' or delay=0.05: a text option's number
        return isinstance(value, (str, int, float)) and not isinstance(value, bool)
    return isinstance(value, kind)


def _wrong_type(where: str, key: str, want: str, value: Any):
    from heli_id.errors import ArgumentError

    article = "an" if want[:1] in "aeiou" else "a"
    return ArgumentError(f"{where}: keyword {key!r} must be {article} {want}, not "
                         f"{type(value).__name__} ({value!r:.40})")


def _check_arguments(where: str, given: Mapping[str, Any], types: Mapping[str, type],
                     required: Sequence[str] = (),
                     ranges: Mapping[str, tuple] | None = None) -> None:
    """Keywords of a function without an experiment's declarations: each given one of its
    type (a text one a str), the ``required`` ones given, each in ``ranges`` (key -> (test,
    what)) passing its test; else :class:`heli_id.errors.ArgumentError` naming the keyword,
    before any work."""
    from heli_id.errors import ArgumentError

    for k in required:
        if given.get(k) is None:
            raise ArgumentError(f"{where}: keyword {k!r} is missing (give {k}=, a "
                                f"{types[k].__name__})")
    for k, kind in types.items():
        v = given.get(k)
        if v is not None and not (isinstance(v, str) if kind is str else _type_ok(v, kind)):
            raise _wrong_type(where, k, kind.__name__, v)
    for k, (test, what) in (ranges or {}).items():
        if given.get(k) is not None and not test(given[k]):
            raise ArgumentError(f"{where}: keyword {k!r} = {given[k]!r}: {what}")


def _check_types(where: str, given: Mapping[str, Any], experiment: str) -> None:
    """Each keyword of the type its option takes (a list of them where it repeats): else a
    :class:`heli_id.errors.ArgumentError` (a ``TypeError``) naming the keyword, before any
    file is read."""
    spec = {o.name: o for o in experiments.get(experiment).all_options()}
    for k, v in given.items():
        if v is None:
            continue
        if k in _SHARED_TYPES:
            ok = isinstance(v, _SHARED_TYPES[k])
            want = " or ".join(t.__name__ for t in _SHARED_TYPES[k])
        else:
            o = spec[k]
            many = o.multiple or o.repeatable
            vals = list(v) if many and isinstance(v, (list, tuple)) else [v]
            kind = str if o.choices is not None else o.type
            ok = all(_type_ok(x, kind) for x in vals)
            want = kind.__name__ + (f" or a list of {kind.__name__}" if many else "")
        if not ok:
            raise _wrong_type(where, k, want, v)


def _refuse_unknown(where: str, given: Mapping[str, Any], known) -> None:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument"
                        f"{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                        f"(it takes {', '.join(sorted(known))})")


def run_fit(experiment: str, data: Paths, *, params: Paths | None = None,
            set: Mapping[str, Any] | None = None, init: Mapping[str, float] | None = None,
            options: Mapping[str, Any] | None = None, run: str | Sequence[str] | None = None,
            columns: str | None = None, var: str | None = None, rig: str | None = None,
            command: str | None = None, outputs: Sequence[PathLike | None] = ()) -> Fit:
    """:func:`fit` with the experiment's options as one mapping (repeatable ones as lists of
    names), the command line that reproduces the run, and the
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
    _check_types(f"fit({experiment!r})", options, experiment)
    _paths(data), _paths(params, "params")
    shared = {k: options.pop(k) for k in FIT_KEYWORDS if k in options}
    options = {k: v for k, v in options.items() if v is not None}
    command = _fit_command(experiment, data, params, shared, options)
    outcome = run_fit(experiment, data, params=params, options=options, command=command,
                      **shared).outcome
    return Fit(outcome, reproduce=command)


def _word(value: Any) -> str:
    return ("true" if value else "false") if isinstance(value, (bool, np.bool_)) else str(value)


def _fit_command(experiment: str, data: Paths, params: Paths | None,
                shared: Mapping[str, Any], options: Mapping[str, Any]) -> str:
    """The ``heli-id fit`` command line a :func:`fit` call is (its keywords are the command's
    options, ``-`` → ``_``), without the outputs: what the files it writes record as the
    command that reproduces them (each writer adds its ``-o`` or ``--report``)."""
    import shlex

    words = ["heli-id", "fit", experiment, *_paths(data)]
    words += [w for p in _paths(params, "params") for w in ("--params", p)]
    for key, flag in (("set", "--set"), ("init", "--init")):
        words += [w for k, v in (shared.get(key) or {}).items() for w in (flag, f"{k}={_word(v)}")]
    run = shared.get("run")
    words += [w for r in ([run] if isinstance(run, str) else run or []) for w in ("--run", r)]
    words += [w for k in ("columns", "var", "rig") if shared.get(k) is not None
              for w in (f"--{k}", str(shared[k]))]
    spec = {o.name: o for o in experiments.get(experiment).all_options()}
    for k, v in options.items():
        o, flag = spec[k], "--" + k.replace("_", "-")
        if o.type is bool and o.choices is None and not o.multiple:
            words.append(flag if v else "--no-" + k.replace("_", "-"))
        elif o.repeatable:
            from heli_id.experiments.base import names

            words += [w for n in names(v) for w in (flag, n)]
        else:
            words += [w for x in (v if isinstance(v, (list, tuple)) else [v])
                      for w in (flag, _word(x))]
    return " ".join(shlex.quote(w) for w in words)


def fit_tf(data: Paths, params: Paths | None = None, **options) -> Fit:
    """A continuous-time transfer function by output error (``heli-id fit tf``): keywords
    ``input``, ``output``, ``poles``, ``zeros``, ``x0``, ``delay``, ``t_start``, ... as
    :func:`fit` takes them. Returns a :class:`Fit`."""
    return fit("tf", data, params, **options)


def fit_hw(data: Paths, params: Paths | None = None, **options) -> Fit:
    """A Hammerstein–Wiener model by output error (``heli-id fit hw``): keywords ``input``,
    ``output``, ``poles``, ``zeros``, ``input_nonlinearity``, ``output_nonlinearity``,
    ``delay``, ``x0``, ``time``, ``validate``, ... as :func:`fit` takes them. Returns a
    :class:`Fit`; the typed model of its file: :func:`load`."""
    return fit("hw", data, params, **options)


def fit_greybox(data: Paths, params: Paths | None = None, **options) -> Fit:
    """A grey-box model file (or a bundled model) fitted by output error (``heli-id fit
    greybox``): keywords ``model``, ``x0``, ``fix``, ``weights``, ``shooting``, ``horizon``,
    ... as :func:`fit` takes them. Returns a :class:`Fit`."""
    return fit("greybox", data, params, **options)


# ------------------------------------------------------------------ models, validate, simulate
def load(path: PathLike, *, model: str | None = None):
    """The typed stored model of a parameter file of any kind (``heli_id.kinds``): a
    :class:`heli_id.kinds.tf.model.TFModel`, ``ArxModel``, ``SSModel``, ``GreyBoxModel``,
    ``RigFile``, … with ``.simulate(record)``, ``.validate(record, …)``, and ``.poles``,
    ``.zeros``, ``.freqresp(w)`` where linear. A record may be given as a log's path;
    ``.validate`` scores a model fit's own window unless given ``window=(t0, t1)`` (``(None,
    None)``: the whole record), as ``heli-id validate`` does. ``model``: a model file or
    bundled name (a grey-box file that records none, or a rig file's values put into that
    model)."""
    from heli_id import kinds

    return kinds.load(os.fspath(path), model=model)


def validate(params: PathLike, data: Paths, *more: PathLike,
             controller: PathLike | None = None, linear: bool = False,
             model: str | None = None, x0: str | None = None, t_start: float | None = None,
             t_end: float | None = None, compare: Sequence[PathLike] = (),
             resample: bool = False, setup: str | None = None, columns: str | None = None,
             var: str | None = None, typical: bool | None = None, command: str | None = None,
             typical_hint: str = "pass typical=True") -> Validation:
    """Compare a model with records it was not fitted to (``heli-id validate``), the same
    numbers as the command.

    Parameters
    ----------
    params : path
        The parameter file of any model kind: a rig's merged file, ``fit tf``, ``arx``,
        ``ss``, ``greybox`` (its model recorded, or given as ``model``), ...
    data : path or sequence of paths
        The records (further ones may follow as positional arguments).
    controller : path, optional
        The log's controller file: compare in closed loop on the logged references (one log).
    linear, compare, resample
        Closed loop: also the linearised model, parameter files of linear kinds, the log put
        on the controller's sample time.
    model : str, optional
        A model file or bundled model name.
    x0 : str, optional
        Open loop: the initial-state rule (estimate, fit, zero, data; default: the fit's own).
    t_start, t_end : float, optional
        The window [s]. ``setup``, ``typical``, ``columns``, ``var``: as on the command line
        (setup and typical are the CE150 model's: refused for another kind's file when given,
        whatever the value; setup left out: auto, and refused with ``controller``).

    Returns
    -------
    Validation
        ``.records`` (one per record, each with ``.fit_percent``), ``.fit_percent``,
        ``.diagnostics``, ``.figures()``, ``.report(path)``.
    """
    from heli_id.workflows import validate as validation
    from heli_id.workflows.validate_models import validate_file

    _check_arguments("validate()", {"x0": x0, "t_start": t_start, "t_end": t_end,
                                    "model": model, "setup": setup, "columns": columns,
                                    "var": var}, VALIDATE_TYPES)
    logs = _paths(data) + [os.fspath(p) for p in more]
    if not logs:
        raise TypeError("validate() needs at least one record (data)")
    if x0 and controller:
        raise TypeError("x0 is for open loop (in the loop the model starts settled)")
    if (linear or compare) and not controller:
        raise TypeError("linear and compare compare closed loops: give controller")
    if controller and len(logs) > 1:
        raise TypeError("controller compares one log in the loop: give one record")
    params = os.fspath(params)
    if controller:
        from heli_id.workflows.simulate import given_options, refuse_in_loop

        refuse_in_loop(given_options(setup=setup))
        out = validation.validate_closed_loop(params, logs[0], os.fspath(controller),
                                              linear=linear, compare=_paths(compare),
                                              resample=resample, typical=bool(typical),
                                              command=command or "", columns=columns, var=var,
                                              model=model, window=(t_start, t_end))
    else:
        out = validate_file(params, logs, t_start=t_start, t_end=t_end, x0=x0, model=model,
                            columns=columns, var=var, command=command or "", setup=setup,
                            typical=typical, typical_hint=typical_hint)
    return Validation(out, tuple(p for p in (params, *logs, controller, model, *compare)
                                 if isinstance(p, (str, os.PathLike))))


def simulate(rig: PathLike, inputs: PathLike, *, controller: PathLike | None = None,
             model: str | None = None, resample: bool = False, setup: str | None = None,
             noise: bool | None = None, seed: int | None = None,
             from_equilibrium: bool | None = None, columns: str | None = None,
             var: str | None = None, typical: bool | None = None,
             typical_hint: str = "pass typical=True") -> Simulation:
    """Simulate an identified model (``heli-id simulate``).

    Parameters
    ----------
    rig : path
        The identified parameters: a rig's merged file, or any model kind's file (``fit tf``,
        ``arx``, ``ss``, ``greybox`` with its model), simulated from rest.
    inputs : path
        Inputs (t, u1[, u2]; a model's own inputs), or with ``controller`` the references of
        the closed loop.
    controller, model, resample, setup, noise, seed, from_equilibrium, columns, var, typical
        As the command line's options. setup, noise, seed, from_equilibrium and typical are
        the CE150 model's: refused for another kind's file when given, whatever the value
        (left out: standard, no noise, seed 0, from rest); setup, noise, seed and
        from_equilibrium are open loop's, refused with ``controller``.

    Returns
    -------
    Simulation
        ``.columns`` (name -> samples, keyed by the signal's name for every kind), ``.units``
        (name -> unit), ``.to_csv(path)`` (every header ``name [unit]``).
    """
    from heli_id import kinds
    from heli_id.io.params import read_params

    from heli_id.errors import InputError

    _check_arguments("simulate()", {"seed": seed, "model": model, "setup": setup,
                                    "columns": columns, "var": var}, SIMULATE_TYPES)
    if seed is not None and seed < 0:
        raise InputError(f"simulate: seed {seed}: the noise's seed is a whole number >= 0")
    rig, inputs = os.fspath(rig), os.fspath(inputs)
    sources = (rig, inputs) + tuple(os.fspath(p) for p in (controller,) if p) + \
        ((model,) if model and os.path.isfile(model) else ())
    params = read_params(rig)
    kind = kinds.kind_of(params, model)
    from heli_id.workflows.simulate import given_options

    open_loop = given_options(setup=setup, noise=noise, seed=seed,
                              from_equilibrium=from_equilibrium)
    if controller:
        from heli_id.workflows.simulate import closed_loop_file, refuse_in_loop

        refuse_in_loop(open_loop)
        out, units = closed_loop_file(rig, inputs, os.fspath(controller), typical=bool(typical),
                                      resample=resample, columns=columns, var=var, model=model)
        meta = {"source": f"heli-id simulate {rig} {inputs} --controller {controller}"
                + (f" --model {model}" if model else "")}
    elif kind == "rig" and params.rig_kind != "quanser":   # the CE150's options
        from heli_id.workflows.simulate import rig_open_loop

        setup = setup or "standard"
        out, units = rig_open_loop(rig, inputs, setup, bool(typical), typical_hint,
                                   noise=bool(noise), seed=seed or 0,
                                   from_equilibrium=bool(from_equilibrium), columns=columns,
                                   var=var)
        meta = {"source": f"heli-id simulate {rig} {inputs}", "setup": setup,
                "noise": bool(noise)}
    else:
        from heli_id.workflows.simulate import stored_open_loop

        out, units = stored_open_loop(rig, inputs, model=model, columns=columns, var=var,
                                      rig_options={**open_loop,
                                                   **given_options(typical=typical)})
        meta = {"source": f"heli-id simulate {rig} {inputs}"
                + (f" --model {model}" if model else "")}
    return Simulation(out, meta, sources, units)


def linearize(rig: PathLike, *, elev: float | None = None, u1: float | None = None,
              setup: str | None = None, typical: bool | None = None,
              typical_hint: str = "pass typical=True") -> LinearModel:
    """Linearise a rig's model (``heli-id model linearize``): the CE150 at a setpoint, a
    Quanser parameter file at hover (elev, u1, setup, typical refused for it, given at any
    value).

    Parameters
    ----------
    rig : path
        The identified parameters (a merged CE150 file, or a Quanser one).
    elev : float, optional
        CE150: the setpoint's elevation [rad] (or give ``u1``).
    u1 : float, optional
        CE150: the setpoint's main-rotor command [MU] (default 0.5 when neither is given).
    setup : str, optional
        CE150 configuration: ``standard`` (the default), ``azimuth-fixed`` or
        ``elevation-fixed``.
    typical : bool, optional
        Fill parameters the file lacks with the manual's typical values.

    Returns
    -------
    LinearModel
        ``.data`` (the ``--json`` object), ``.poles``, ``.to_mat(path)``.
    """
    from heli_id.models import rig as rigmodel

    rig = os.fspath(rig)
    if rigmodel.rig_kind(rig) == "quanser":
        if any(v is not None for v in (elev, u1, setup, typical)):
            raise TypeError("the Quanser helicopter is linearised at hover with the file's "
                            "values (no elev, u1, setup or typical)")
        return LinearModel(rigmodel.linearize_quanser(rig), (rig,))
    if elev is not None and u1 is not None:
        raise TypeError("give elev or u1, not both")
    from heli_id.kinds.rig.model import rig_file

    m = rigmodel.load_rig(rig_file(rig), setup or "standard", bool(typical), typical_hint)
    return LinearModel(rigmodel.linearize(m, elev=elev, u1=u1), (rig,),
                       rigmodel.typical_text(m))


# ------------------------------------------------------------------ the other commands
def merge_params(files: Paths) -> Parameters:
    """Parameter files merged in order, later values winning, provenance kept (``heli-id
    params merge``): ``.params``, ``.to_params(path)``. Rig files, with at most one model
    fit's file among them (two models' files merged would make neither model: the later
    one's coefficients over the earlier one's, the earlier one's extra ones left)."""
    from heli_id import kinds
    from heli_id.errors import InputError
    from heli_id.io.params import merge_params as merge, read_params

    paths = _paths(files, "files")
    if not paths:
        raise InputError("params merge: no parameter file given")
    seen: dict[bytes, tuple[str, str]] = {}   # content -> (file, model kind): one model
    for p in paths:
        kind = kinds.kind_of(read_params(p))
        if kind != "rig":
            with open(p, "rb") as fh:
                seen.setdefault(fh.read(), (p, kind))
        if len(seen) > 1:
            (f1, k1), (f2, k2) = seen.values()
            raise InputError(f"params merge: {f1} (kind {k1}) and {f2} (kind {k2}) are two "
                             "models' files: merged they make neither model (merge one "
                             "model's file with rig files); nothing was written")
    return Parameters(merge(paths), tuple(paths))


def convert(sources: Sequence[str], *, resample: float | None = None, var: str | None = None,
            set: Mapping[str, Any] | None = None, run: str | None = None) -> Joined:
    """Logs that share a time vector (or put on one with ``resample`` [s]) joined into one
    record (``heli-id convert FILE[:COLUMNS]...``): ``.columns``, ``.meta``, ``.left_out``,
    ``.write(path)``; ``run`` picks the run of every HDF5 source holding several."""
    from heli_id.errors import InputError
    from heli_id.io.convert import join, left_out, parse_source

    _check_arguments("convert()", {"resample": resample, "var": var, "set": set, "run": run},
                     {"resample": float, "var": str, "set": Mapping, "run": str})
    sources = _paths(sources, "sources")
    if not sources:
        raise InputError("convert: no log given: name at least one FILE[:COLUMNS]")
    cols, meta, recs = join(sources, resample=resample, var=var, sets=dict(set or {}), run=run)
    return Joined(cols, meta, recs, left_out(sources, recs, var),
                  tuple(parse_source(x)[0] for x in sources))


#: the keywords of the functions without an experiment's declarations, and their types
VALIDATE_TYPES = {"x0": str, "t_start": float, "t_end": float, "model": str, "setup": str,
                  "columns": str, "var": str}
SIMULATE_TYPES = {"seed": int, "model": str, "setup": str, "columns": str, "var": str}
EXCITE_TYPES = {"duration": float, "amplitude": float, "dt": float, "offset": float,
                "column": str, "clock": float, "bits": int, "seed": int, "f_min": float,
                "f_max": float, "period": float, "odd": bool}


def excite(signal: str, *, duration: float, amplitude: float, dt: float = 0.01,
           offset: float = 0.0, column: str = "u1", **options) -> Signal:
    """An identification input (``heli-id excite prbs|multisine``): ``signal`` "prbs" (keywords
    ``clock``, ``bits``, ``seed``) or "multisine" (``f_min``, ``f_max``, ``period``, ``odd``);
    every option checked as the command checks it. ``.to_csv(path)``, ``.report(path)``."""
    from heli_id.simulation import excitation as ex

    known = {"prbs": ("clock", "bits", "seed"), "multisine": ("f_min", "f_max", "period", "odd")}
    if signal not in known:
        raise TypeError(f"excite(): signal must be 'prbs' or 'multisine', not {signal!r}")
    _refuse_unknown(f"excite({signal!r})", options, known[signal])
    _check_arguments(f"excite({signal!r})", {"duration": duration, "amplitude": amplitude,
                                             "dt": dt, "offset": offset, "column": column,
                                             **options}, EXCITE_TYPES,
                     ("clock",) if signal == "prbs" else ("f_min", "f_max"))
    checked = {k: options.get(k) for k in known[signal] if k not in ("bits", "seed", "odd")}
    ex.check_signal(f"excite {signal}", duration=duration, dt=dt, amplitude=amplitude,
                    offset=offset, column=column, **checked)
    if signal == "prbs":
        seed = options.get("seed", 1)
        t, u = ex.prbs(duration, dt, options["clock"], amplitude, offset,
                       bits=options.get("bits"), seed=seed)
        meta = {"signal": "prbs", "clock": options["clock"], "amplitude": amplitude,
                "offset": offset, "seed": seed}
    else:
        period = options.get("period") or duration
        t, u = ex.multisine(duration, dt, options["f_min"], options["f_max"], amplitude, offset,
                            period, bool(options.get("odd")))
        meta = {"signal": "multisine", "f_min": options["f_min"], "f_max": options["f_max"],
                "amplitude": amplitude, "offset": offset, "period": period,
                "odd": bool(options.get("odd"))}
    return Signal(t, u, column, signal, meta)


def sampling(rig: PathLike, *, elev: float | None = None, u1: float | None = None,
             setup: str = "standard", typical: bool = False,
             typical_hint: str = "pass typical=True") -> Sampling:
    """The manual's two sampling-period rules per channel of a CE150 parameter file and one
    recommended Ts (``heli-id sampling``): ``.summary``, ``.report(path)``."""
    from heli_id.models import rig as rigmodel

    from heli_id.kinds.rig.model import rig_file

    rigmodel.check_setpoint(elev, u1)
    m = rigmodel.load_rig(rig_file(os.fspath(rig)), setup, typical, typical_hint)
    if elev is None and u1 is None:
        u1 = 0.5
    return Sampling(m, rigmodel.analyse(m, elev, u1))


def batch(manifests: Paths, *, out: PathLike = "batch", jobs: int = 1,
          scheduler: str | None = None, force: bool = False, baseline: PathLike | None = None,
          drift_sigma: float = 3.0, tls: Mapping[str, str] | None = None, progress=None) -> list:
    """A lab's rigs at once (``heli-id batch``): one result per rig (``.rig_id``,
    ``.statuses``, ``.params_path``, ``.drift``)."""
    from heli_id.workflows.batch import run_batch

    given = {"jobs": jobs, "drift_sigma": drift_sigma,      # scheduler: an address or a Client
             "scheduler": None if hasattr(scheduler, "submit") else scheduler}
    _check_arguments("batch()", given, {"jobs": int, "drift_sigma": float, "scheduler": str},
                     ranges={
                         "jobs": (lambda v: 1 <= v <= 256, "1 to 256 rigs at once (--jobs)"),
                         "drift_sigma": (lambda v: 0 < v < np.inf, "a positive, finite number "
                                         "of combined standard errors (--drift-sigma)")})
    return run_batch(_paths(manifests, "manifests"), os.fspath(out), jobs=jobs,
                     scheduler=scheduler, force=force,
                     baseline=os.fspath(baseline) if baseline else None,
                     drift_sigma=drift_sigma, progress=progress, tls=dict(tls) if tls else None)


def demo(out: PathLike = "reports"):
    """The bundled rigs end to end into ``out`` (``heli-id demo``): the lines it prints, one
    at a time as each part is done (an iterator)."""
    from heli_id.workflows.demo import run_demo

    return run_demo(os.fspath(out))


def report(files: Paths, output: PathLike, *, title: str | None = None) -> int:
    """Parameter files composed into one PDF with a contents page (``heli-id report``): the
    number of parts written."""
    from heli_id.workflows.lab_report import lab_report

    _check_arguments("report()", {"title": title, "files": _paths(files, "files")},
                     {"title": str}, ranges={"files": (bool, "give at least one parameter file")})
    return lab_report(_paths(files, "files"), os.fspath(output), title)


__all__ = ["Covariance", "Fit", "Joined", "LinearModel", "Parameters", "Sampling", "Signal",
           "Simulation", "Validation", "batch", "convert", "demo", "excite", "fit",
           "fit_greybox", "fit_hw", "fit_tf", "linearize", "load", "merge_params", "option_names",
           "report", "run_fit", "sampling", "simulate", "validate"]
