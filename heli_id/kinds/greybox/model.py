"""The stored grey-box model of a ``fit greybox`` parameter file: :class:`GreyBoxModel`, a
model file (or bundled model) with the file's parameter values.

The file records its model in its fit's provenance (``diagnostics.model``): a bundled model's
name, or a model file's path (relative to the parameter file) with its SHA-256. A parameter
file is data: the recorded path is only a hint, run only while the file there has the recorded
hash; a model the user names (``--model``) always wins. ``[matrices.x0]`` holds the estimation
record's fitted initial state (``--x0 fit``).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np

from heli_id.errors import InputError
from heli_id.solvers.residuals import Trace, output_residuals
from heli_id.solvers.metrics import fit_percent
from heli_id.kinds.base import (StoredModel, Validation, as_params, as_records, file_hashes,
                                last_fit, windowed)
from heli_id.report.figures import simulation_figures


def recorded_model(params, path: str) -> tuple[str, str | None]:
    """The model a grey-box parameter file records: a bundled name, or its model file (path
    relative to the parameter file) when the file there still has the recorded SHA-256:
    (spec, the SHA-256 its bytes must have when loaded; None for a bundled name)."""
    prov = last_fit(params, ("greybox",)) or {}
    m = (prov.get("diagnostics") or {}).get("model") or {}
    if not isinstance(m, dict):
        m = {}
    if m.get("name"):
        from heli_id.models.modelfile import BUNDLED

        if str(m["name"]) not in BUNDLED:
            raise InputError(f"{path}: records the model '{m['name']}', not a bundled one: "
                             "give the model with --model FILE")
        return str(m["name"]), None
    if not isinstance(m.get("path"), str) or not m["path"]:
        raise InputError(f"{path}: a fit greybox parameter file that does not record its "
                         "model: give it, --model NAME|FILE (the one it was fitted with)")
    rel = str(m["path"])
    full = rel if os.path.isabs(rel) else \
        os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), rel))
    if not isinstance(m.get("sha256"), str) or len(m["sha256"]) != 64:
        raise InputError(f"{path}: records the model file {rel} without its SHA-256: a "
                         f"recorded path is not run; give the model with --model {rel}")
    if not os.path.isfile(full):
        raise InputError(f"{path}: its model file {rel} ({full}) is missing: give the "
                         "model with --model FILE")
    with open(full, "rb") as fh:
        sha = hashlib.sha256(fh.read()).hexdigest()
    if sha != m["sha256"]:
        raise InputError(f"{path}: the model file {full} changed since the fit (SHA-256 "
                         f"{sha[:12]}…, fitted with {str(m['sha256'])[:12]}…): give --model "
                         f"{rel} to validate the file's values with it as it is now")
    return full, sha


def fitted_x0(params) -> str | None:
    """The --x0 the parameter file's grey-box fit used (its provenance), if it says."""
    for p in reversed(params.provenance):
        x0 = (p.get("options") or {}).get("x0")
        if p.get("experiment") == "greybox" and x0 in ("zero", "estimate", "data"):
            return x0
    return None


def fitted_horizon(params, path: str) -> float | None:
    """The prediction horizon [s] the parameter file's grey-box fit used (--horizon; its
    provenance), None for a simulation fit."""
    for p in reversed(params.provenance):
        if p.get("experiment") != "greybox":
            continue
        h = (p.get("options") or {}).get("horizon")
        if h is None:
            return None
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not 0 < h < float("inf"):
            raise InputError(f"{path}: the grey-box fit records the horizon {h!r}: not a "
                             "positive duration [s] (fit it again)")
        return float(h)
    return None


def _bundled_dir() -> str:
    from heli_id.models.modelfile import bundled_path

    return os.path.dirname(bundled_path("ce150"))


@dataclass(frozen=True, kw_only=True)
class GreyBoxModel(StoredModel):
    """A model file's ODE with the parameter file's values (see the module's docstring)."""

    kind = "greybox"
    what = "a grey-box model"
    x0_modes = ("estimate", "fit", "zero", "data")

    spec: str                          # the model as given or recorded (name or path)
    model: object                      # heli_id.models.modelfile.ModelFile
    values: dict[str, float]
    x0_said: bool = True               # the fit recorded its --x0
    horizon: float | None = None       # the fit's --horizon [s]: scored by its predictions

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "GreyBoxModel":
        from heli_id.models.modelfile import model_for, parameter_values

        params, path = as_params(source)
        spec, sha = (model, None) if model else recorded_model(params, path)
        mf = model_for(spec, sha)
        values, missing = parameter_values(mf, params)
        if missing:
            raise InputError(f"{path}: lacks the parameters {', '.join(missing)} of the model "
                             f"{mf.path} (fit them: heli-id fit greybox DATA --model "
                             f"{spec} -o model.toml, then validate model.toml)")
        fx = fitted_x0(params)
        return cls(path=path, params=params, inputs=tuple(mf.inputs), outputs=tuple(mf.outputs),
                   x0=fx or "estimate", x0_said=fx is not None, spec=spec, model=mf,
                   values=values, horizon=fitted_horizon(params, path))

    def units(self) -> dict[str, str]:
        mf = self.model
        return {s: u for s, u in zip(mf.states, mf.state_units) if u}

    def fitted_state(self) -> np.ndarray:
        """The initial state the file's fit estimated (``[matrices.x0]``), for ``--x0 fit``."""
        x0 = self.params.matrices.get("x0") or {}
        try:
            v = np.asarray(x0.get("value", []), float).ravel()
        except (TypeError, ValueError):
            v = np.zeros(0)
        if v.size != len(self.model.states) or not np.all(np.isfinite(v)):
            raise InputError(f"{self.path}: --x0 fit needs the fitted initial state of the "
                             f"model's {len(self.model.states)} states ([matrices.x0]); the "
                             f"file holds {v.size} values (fit it again with this version)")
        return v

    # ------------------------------------------------------------------ records
    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        """The model driven by the record's inputs (columns named as the model's INPUTS),
        from rest (``x0`` zero, the default) or from the fit's initial state (``fit``), RK4
        with the substeps its fastest eigenvalue needs: t, inputs, outputs and states."""
        from heli_id.models.integrate import rk4
        from heli_id.models.modelfile import substeps_at

        mode = x0 or "zero"
        if mode not in ("zero", "fit"):
            raise InputError(f"simulate: --x0 {mode}: a simulation starts from rest (zero) or "
                             "from the fit's initial state (fit)")
        mf = self.model
        t = record.uniform_time(2, "a simulation")
        missing = [c for c in mf.inputs if not record.has(c)]
        if missing:
            raise InputError(f"{record.label}: model {mf.path} takes the input '{missing[0]}', "
                             f"which the file lacks (columns: {', '.join(record.columns)})")
        U = np.column_stack([record.signal(c) for c in mf.inputs]) if mf.inputs else \
            np.zeros((t.size, 0))
        p = np.array([self.values[k] for k in mf.param_names], float)
        x = self.fitted_state() if mode == "fit" else \
            mf.states_from([0.0] * len(mf.outputs), np.zeros(len(mf.states)), {})
        dt = float(t[1] - t[0])
        F = rk4(mf.f, x.size, len(mf.inputs), p.size, dt, substeps_at(mf, [(x, U[0])], p, dt))
        X, Y = np.zeros((t.size, x.size)), np.zeros((t.size, len(mf.outputs)))
        for k in range(t.size):
            X[k], Y[k] = x, np.array(mf.h(x, U[k], p)).ravel()
            if k + 1 < t.size:
                x = np.array(F(x, U[k], p)).ravel()
        if not np.all(np.isfinite(Y)):
            raise InputError(f"{mf.path}: the model diverges on {record.label} with the values "
                             f"of {self.path}")
        out = {"t": t, **{c: U[:, i] for i, c in enumerate(mf.inputs)},
               **{c: Y[:, j] for j, c in enumerate(mf.outputs)}}
        out.update({s: X[:, i] for i, s in enumerate(mf.states) if s not in out})
        return out

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = "") -> Validation:
        """Each record scored as ``fit greybox --validate`` scores it
        (:mod:`heli_id.kinds.greybox.validation`): simulated, its initial states per ``x0``
        (as in ``fit greybox``, or ``fit``: the fit's own, held; by default as the file's
        fit treated them), or for a horizon fit by the horizon's predictions: fit % per
        output (all records together, and one validation record each), residual tests,
        plots."""
        from heli_id.kinds.greybox.validation import (check_horizon_x0, percent_kind,
                                                      validate_greybox_record)
        from heli_id.io.plain import json_safe

        records = as_records(records)
        mf, values = self.model, self.values
        notes = []
        if x0 is None:
            notes.append(f"initial states: --x0 {self.x0}, as " + (
                f"the fit of {self.path} took them" if self.x0_said else "by default"))
        x0 = self.x0_mode(x0)
        check_horizon_x0(x0, self.horizon, "--x0", f"validate {self.path}")
        if self.horizon is not None:
            notes.append(f"scored by {percent_kind(self.horizon)}, the rule of the fit of "
                         f"{self.path} (--horizon {self.horizon:g})")
        recs = windowed(records, *window)
        try:                          # an estimate starts from the fit's own state too
            stored = self.fitted_state()
        except InputError:
            if x0 == "fit":
                raise
            stored = None
        done = [validate_greybox_record(mf, values, r, x0, stored, horizon=self.horizon)
                for r in recs]
        figs, warns = [], []
        diags = {"kind": "greybox", "fit_percent": {}, "rmse": {},
                 "fit_percent_kind": percent_kind(self.horizon), "x0": x0,
                 "model": {"path": mf.path, "sha256": mf.sha256}}
        if self.horizon is not None:
            diags["horizon_s"] = self.horizon
        for j, name in enumerate(mf.outputs):
            traces = [Trace(p.t, p.Y[:, j], yp[:, j], None, p.label) for _, (p, yp, _) in done]
            unit = recs[0].unit(name)
            res = output_residuals(traces, [p.U for _, (p, _, _) in done], mf.inputs, unit)
            figs += simulation_figures(name, traces, res.check, name, unit, res.figure_input)
            warns += [f"{name}: {w}" for w in res.warnings]
            diags.setdefault("residual_tests", {})[name] = res.tests
            ys, yh = (np.concatenate([getattr(tr, a) for tr in traces]) for a in ("y", "yhat"))
            diags["fit_percent"][name] = fit_percent(ys, yh)
            diags["rmse"][name] = float(np.sqrt(np.mean((ys - yh) ** 2)))
            diags.setdefault("units", {})[name] = unit
        diags["initial_states"] = [dict(zip(mf.states, map(float, x))) for _, (_, _, x) in done]
        diags["validation"] = [rec.to_json() for rec, _ in done]
        inputs = file_hashes(self.path, *sorted({r.path for r in recs})) + (
            [] if mf.path.startswith(_bundled_dir()) else file_hashes(mf.path))
        return Validation(json_safe(diags), figs, warns, inputs, command, notes)


MODEL = GreyBoxModel
