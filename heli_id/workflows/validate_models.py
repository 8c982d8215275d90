"""``heli-id validate PARAMS.toml LOG...``: the parameter file of any model kind on records it
was not fitted to (MATLAB ``compare``), open loop.

The kind is what the parameter file records: the last provenance entry of a model fit
(``tf``, ``arx``, ``greybox``, ``ss``), else a rig's merged file (``rig``: the CE150 model;
with ``--model`` a model file with the file's values, as a grey-box file). One table,
:data:`VALIDATORS`, maps the kind to its validator::

    validator(params: ParameterSet, records: list[Record], *, t_start: float | None,
              t_end: float | None, x0: str | None, model: str | None)
        -> list[ValidationRecord] | tuple[list[ValidationRecord], list[Figure]]

``records`` are the logs as read (the validator cuts them to ``[t_start, t_end]`` and starts
each simulation by ``x0``: ``estimate``, ``fit`` (the estimation record's fitted initial
state, ``[matrices.x0]``), ``zero``, ``data``, or None: the fit's own ``--x0``); ``model`` is
``--model`` as given (None unless the user named one). The parameter file's path is
``params.sources``' (any value). The rig and grey-box entries may return a whole
:class:`heli_id.workflows.validate.Validation` (their residual tests and diagnostics kept).

A kind a later issue adds registers itself here: ``VALIDATORS["ss"] = validate_ss`` (its
module, :mod:`heli_id.experiments.generic.ss`, is imported on first use through
:data:`LAZY`).
"""

from __future__ import annotations

import hashlib
import importlib
import os
from typing import Callable

from heli_id.errors import InputError
from heli_id.experiments.generic.validating import last_fit, source_path, windowed  # noqa: F401
from heli_id.fitting.validation_records import carry_over_warnings


# ------------------------------------------------------------------ rig and grey-box
def validate_rig(params, records, *, t_start=None, t_end=None, x0=None, model=None,
                 setup: str = "auto", typical: bool = False):
    """A rig's merged file: the CE150 model on each record (initial state estimated)."""
    from heli_id.workflows.validate import Validation, validate

    if model:
        return validate_greybox(params, records, t_start=t_start, t_end=t_end, x0=x0,
                                model=model)
    if x0 not in (None, "estimate"):
        raise InputError(f"validate: --x0 {x0}: the CE150 model's initial state is always "
                         "estimated on the record (--x0 goes with fit tf, arx, greybox, ss "
                         "files or --model)")
    path = source_path(params)
    outs = [validate(path, r.path, setup=setup, typical=typical, record=r)
            for r in windowed(records, t_start, t_end)]
    first = outs[0]
    diags = dict(first.diagnostics)
    diags["validation"] = [v for o in outs for v in o.diagnostics["validation"]]
    return Validation(diags, [f for o in outs for f in o.figures],
                      [w for o in outs for w in o.warnings], first.inputs, "", first.notes)


def recorded_model(params, path: str) -> str:
    """The model a grey-box parameter file records: a bundled name, or its model file (path
    relative to the parameter file), refused when missing or changed since the fit."""
    prov = last_fit(params, ("greybox",)) or {}
    m = (prov.get("diagnostics") or {}).get("model") or {}
    if m.get("name"):
        return str(m["name"])
    if not m.get("path"):
        raise InputError(f"{path}: a fit greybox parameter file that does not record its "
                         "model: give it, --model NAME|FILE (the one it was fitted with)")
    full = m["path"] if os.path.isabs(m["path"]) else \
        os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), m["path"]))
    if not os.path.isfile(full):
        raise InputError(f"{path}: its model file {m['path']} ({full}) is missing: give the "
                         "model with --model FILE")
    with open(full, "rb") as fh:
        sha = hashlib.sha256(fh.read()).hexdigest()
    if m.get("sha256") and sha != m["sha256"]:
        raise InputError(f"{path}: the model file {full} changed since the fit (SHA-256 "
                         f"{sha[:12]}…, fitted with {str(m['sha256'])[:12]}…): give --model "
                         f"{m['path']} to validate the file's values with it as it is now")
    return full


def validate_greybox(params, records, *, t_start=None, t_end=None, x0=None, model=None):
    """A grey-box file (or a rig file with --model): its model with the file's values."""
    from heli_id.workflows.validate import validate_model

    path = source_path(params)
    spec = model or recorded_model(params, path)
    return validate_model(path, None, spec, x0=x0, records=windowed(records, t_start, t_end))


def _tf(params, records, **kw):
    from heli_id.experiments.generic.tf import validate_tf_file

    return validate_tf_file(params, records, **kw)


def _arx(params, records, **kw):
    from heli_id.experiments.generic.arx import validate_arx_file

    return validate_arx_file(params, records, **kw)


VALIDATORS: dict[str, Callable] = {
    "rig": validate_rig,
    "tf": _tf,
    "arx": _arx,
    "greybox": validate_greybox,
    # "ss": registered by the state-space fit (issue 27), see LAZY
}
# kinds whose validator lives in a module imported on first use: kind -> "module:function"
LAZY: dict[str, str] = {"ss": "heli_id.experiments.generic.ss:validate_ss",
                        "hw": "heli_id.kinds.hw.model:validate_hw_file"}
MODEL_KINDS = ("tf", "arx", "greybox", "ss", "hw")


def file_kind(params, model: str | None = None) -> str:
    """What a parameter file is a model of: its last model fit's kind, else ``greybox`` with
    --model, else ``rig``."""
    prov = last_fit(params, MODEL_KINDS)
    if prov is not None:
        return str(prov["experiment"])
    return "greybox" if model else "rig"


def validator(kind: str) -> Callable:
    if kind not in VALIDATORS and kind in LAZY:
        mod, fn = LAZY[kind].split(":")
        try:
            VALIDATORS[kind] = getattr(importlib.import_module(mod), fn)
        except (ImportError, AttributeError):
            raise InputError(f"validate: a fit {kind} parameter file, but this version of "
                             f"heli-id cannot validate {kind} models") from None
    return VALIDATORS[kind]


def validate_file(path: str, data: list[str], *, t_start=None, t_end=None, x0=None,
                  model=None, columns=None, var=None, command: str = "", setup: str = "auto",
                  typical: bool = False):
    """``heli-id validate PARAMS.toml LOG...``: one :class:`heli_id.workflows.validate.Validation`
    whose ``diagnostics.validation`` lists one record per log (per run of a log)."""
    from heli_id.io.params import read_params
    from heli_id.io.load import load_records
    from heli_id.workflows.runner import json_safe
    from heli_id.workflows.validate import Validation, file_hashes

    params = read_params(path)
    if not params.sources:
        params.sources = {"": path}
    kind = file_kind(params, model)
    records = [r for d in data for r in load_records(d, columns=columns, var=var)]
    fn = validator(kind)
    extra = {"setup": setup, "typical": typical} if kind == "rig" else {}
    if kind == "ss":
        extra = {"figures": (ss_figures := [])}
    out = fn(params, records, t_start=t_start, t_end=t_end, x0=x0, model=model, **extra)
    if isinstance(out, Validation):
        out.command = command
        out.diagnostics = json_safe(out.diagnostics)
        return out
    recs, figs = (out, []) if isinstance(out, list) else (list(out[0]), list(out[1]))
    if kind == "ss":
        figs = ss_figures
    prov = last_fit(params, MODEL_KINDS) or {}
    est = (prov.get("diagnostics") or {}).get("fit_percent")
    warns = carry_over_warnings(est, recs) if isinstance(est, (int, float, dict)) else []
    diags = {"kind": kind, "validation": [r.to_json() for r in recs]}
    if recs:
        diags["fit_percent"], diags["rmse"] = recs[0].by_output(), recs[0].by_output("rmse")
        diags["x0"] = recs[0].x0
    return Validation(json_safe(diags), figs, warns, file_hashes(path, *data), command,
                      [f"a fit {kind} parameter file; initial state: {recs[0].x0}"]
                      if recs else [])


