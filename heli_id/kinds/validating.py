"""Validation records of the generic fits (``tf``, ``arx``, ``greybox``, ``ss``): the options
every fit of a model shares, the window and initial-state rule, the figure of each record.

- ``--validate FILE`` (repeatable; a file with several runs gives one record per run);
- ``--validate-t-start/--validate-t-end`` [s]: the part of each validation record used
  (either given: that window, the other end open; neither: the fit's ``--t-start/--t-end``);
- ``--validate-x0 estimate|fit|zero``: the initial state of each validation simulation
  (default: the fit's own ``--x0``): estimated on the validation record (MATLAB ``compare``'s
  default), the estimation record's fitted one (a benchmark's rule: the test record starts
  from the same unknown state; the parameter file stores it as ``[matrices.x0]``), or rest;
  ARX adds ``data`` (its own: the record's first samples), :mod:`heli_id.kinds.arx.validation`.

Each record gives one :class:`heli_id.solvers.validation_records.ValidationRecord`; the list
goes to ``diagnostics.validation``, one figure per record and output (measured, simulated,
error) to the report, and a warning when the model does not carry over.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Option, names
from heli_id.solvers.validation_records import ValidationRecord
from heli_id.report.figures import Figure, Series

X0_MODES = ("estimate", "fit", "zero")


def validate_options(what: str = "fit % of the model on it", modes=X0_MODES,
                     x0_help: str | None = None) -> tuple[Option, ...]:
    """The options of every fit of a model that takes validation records (``modes``,
    ``x0_help``: a kind's own initial-state rules, where they are not a state's)."""
    return (
        Option("validate", str, None, f"validation record (a file; repeatable): {what}",
               path=True, multiple=True),
        Option("validate_t_start", float, None, "use only samples of the validation records "
               "with t >= this [s] (default: --t-start, unless --validate-t-end is given)"),
        Option("validate_t_end", float, None, "use only samples of the validation records with "
               "t <= this [s] (default: --t-end, unless --validate-t-start is given)"),
        Option("validate_x0", str, None, x0_help or "initial state on the validation "
               "records: estimate (on each record), fit (the estimation record's fitted one), "
               "zero (at rest); default: as --x0", choices=tuple(modes)),
    )


def window_of(options: Mapping[str, Any]) -> tuple[float | None, float | None]:
    """The validation window: ``--validate-t-start/--validate-t-end`` when either is given
    (the other then open: the record's start or end), else the fit's ``--t-start/--t-end``."""
    a = options.get("validate_t_start")
    b = options.get("validate_t_end")
    if a is None and b is None:
        return options.get("t_start"), options.get("t_end")
    return a, b


def window_names(options: Mapping[str, Any]) -> tuple[str, str]:
    """The options that set the validation window (:func:`window_of`): the names its
    refusals give."""
    if options.get("validate_t_start") is None and options.get("validate_t_end") is None:
        return "--t-start", "--t-end"
    return "--validate-t-start", "--validate-t-end"


def check_validation(experiment: str, options: Mapping[str, Any]) -> None:
    """The validation options of a fit, at the edge: ``--validate-t-start/-t-end`` or
    ``--validate-x0`` only with ``--validate`` (they set the validation records' window and
    initial state: without a record they would be dropped in silence), and a window whose
    start is before its end."""
    given = [k for k in ("validate_t_start", "validate_t_end", "validate_x0")
             if options.get(k) is not None]
    if given and not options.get("validate"):
        raise InputError(f"{experiment}: --{given[0].replace('_', '-')} without --validate: it "
                         "sets the validation records' window or initial state, and none is "
                         "given (give --validate FILE)")
    a, b = options.get("validate_t_start"), options.get("validate_t_end")
    if a is not None and b is not None and not a < b:
        raise InputError(f"{experiment}: --validate-t-start {a:g} s is not before "
                         f"--validate-t-end {b:g} s")


def validation_inputs(options: Mapping[str, Any]) -> list:
    """The validation records (``--validate``), each cut to the validation window."""
    recs = options.get("validate") or []
    t0, t1 = window_of(options)
    return [r.window(t0, t1, window_names(options)) if "t" in r.columns else r for r in recs]


def x0_mode(options: Mapping[str, Any], own: str | None = None) -> str:
    """``--validate-x0``, else the fit's own ``--x0`` (``own`` when the fit names it
    otherwise)."""
    v = options.get("validate_x0")
    return v if v else (own or str(options.get("x0") or "estimate"))


def same_sample_time(vrec, T: float, Tv: float) -> None:
    if abs(Tv - T) > 1e-6 * T:
        raise InputError(f"{vrec.label}: sample time {Tv:g} s differs from the estimation "
                         f"record's {T:g} s")


def record_figure(prefix: str, rec: ValidationRecord, t, y, yhat, output: str,
                  unit: str) -> Figure:
    """One validation record of one output: measured, simulated, and their difference."""
    fp = rec.by_output().get(output, rec.by_output().get(""))
    u = f" [{unit}]" if unit and unit != "1" else ""
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    return Figure(f"{prefix}_validation_{_safe(rec.file)}", "t [s]", f"{output}{u}",
                  [Series(t, y, "measured"),
                   Series(t, yhat, f"simulated model ({fp:.1f} %)", "dashed"),
                   Series(t, y - yhat, "error (measured − simulated)", color="C3")],
                  caption=f"validation on {rec.file} [{rec.window[0]:.4g} s, "
                          f"{rec.window[1]:.4g} s], x0 {rec.x0}: {output} measured, simulated "
                          f"(fit {fp:.1f} %) and the error")


def _safe(label: str) -> str:
    import os

    return "".join(c if c.isalnum() else "_" for c in os.path.basename(label))


CE150_DEFAULTS = {"input": "u1", "output": "y_elev"}


def check_signals(experiment: str, options: Mapping[str, Any]) -> None:
    """The --input/--output signals of a generic fit: each named once, none both an input and
    an output, none the time column (a model of ``t``, or of u1 from u1, is no model)."""
    seen: dict[str, str] = {}
    for key in ("input", "output"):
        for name in names(options.get(key)):
            if not name:
                continue
            if name == "t":
                raise InputError(f"{experiment}: --{key} t: the time column is not a signal")
            if name in seen:
                raise InputError(f"{experiment}: --{key} {name}: already given as --{seen[name]} "
                                 "(each signal once, as an input or as an output)")
            seen[name] = key


def check_columns(rec, experiment: str, options: Mapping[str, Any]) -> None:
    """The --input/--output signals a generic fit reads (:func:`check_signals`): the CE150's
    defaults (u1, y_elev) hold only where the log has those columns; otherwise the refusal
    lists the columns. The validation options are checked with them
    (:func:`check_validation`)."""
    check_signals(experiment, options)
    check_validation(experiment, options)
    for key in ("input", "output"):
        for name in names(options.get(key)):
            if rec.has(name):
                continue
            cols = ", ".join(c for c in list(rec.columns) + list(rec.text) if c != "t")
            if name == CE150_DEFAULTS[key]:
                raise InputError(f"{rec.label}: no column '{name}' (the CE150's default "
                                 f"--{key}): name the {key} signal with --{key} (the log's "
                                 f"columns: {cols})")
            raise rec.missing([name])
    for name in names(options.get("output")):
        y = rec.columns.get(name)
        if y is not None and y.size and np.all(y == y[0]):
            raise InputError(f"{rec.label}: column '{name}' is constant ({y[0]:g}): an output "
                             "that never moves has no dynamics to fit")


def check_delay(kind: str, delay: float, records, option: str = "--delay",
                inputs=()) -> None:
    """An input delay [s] shorter than every record it is fitted on, and short enough that
    each of ``inputs``, delayed so, still moves within some record (else its response is
    never seen), or one line naming the record."""
    given = f"{option}{delay:g}" if option.endswith("=") else f"{option} {delay:g}"
    seen = {u: False for u in inputs}
    moves = {u: False for u in inputs}            # undelayed (a constant input: its own check)
    for rec in records:
        if not rec.has("t"):
            continue
        t = rec.signal("t")
        span = float(np.ptp(t))
        if span and delay >= span:
            raise InputError(f"{kind}: {given} s: not shorter than the record "
                             f"{rec.label} ({span:g} s): its response is never seen")
        early = t <= t[-1] - delay                # what the record sees of the input
        for u in (u for u in inputs if rec.has(u)):
            moves[u] = moves[u] or np.ptp(rec.signal(u)) > 0
            seen[u] = seen[u] or np.ptp(rec.signal(u)[early]) > 0
    still = [u for u, moved in seen.items() if moves[u] and not moved]
    if still and records:
        raise InputError(f"{kind}: {given} s: {still[0]} delayed so does not move within "
                         f"{'any record' if len(records) > 1 else records[0].label}: its "
                         "response is never seen")
