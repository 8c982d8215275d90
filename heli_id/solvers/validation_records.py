"""Validation records: how a model does on a record it was not fitted to.

One :class:`ValidationRecord` per validation record, the same in every fit of a model
(``fit tf``, ``arx``, ``greybox``, ``ss``) and in ``heli-id validate``; ``--json`` lists them
as ``diagnostics.validation = [{"file", "window": [t0, t1], "x0", "fit_percent", "rmse"}]``.

    fit % = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖)        (MATLAB ``compare``)
    rmse  = √(mean((y − ŷ)²))                  (in the output's unit)

``fit_percent`` and ``rmse`` are plain numbers for a one-output model, objects keyed by output
otherwise. ``window`` holds the times actually used (the first and last sample), ``x0`` the
initial-state mode of the simulation (``estimate``, ``fit``, ``zero``, ``data``: for ARX the
record's first samples start it); ``fit_percent_kind``, where a kind says it, what the fit % is
of (``simulation``, or a grey-box horizon fit's predictions).

:func:`carry_over_warnings` says when a model does not carry over: a validation fit more than
:data:`CARRY_OVER_POINTS` below the estimation fit of the same output.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from heli_id.solvers.metrics import fit_percent as _fit_percent, rmse
from heli_id.solvers.rests import held_stretches, held_text

CARRY_OVER_POINTS = 10.0
CARRY_OVER_HINT = ("check the window (--validate-t-start/--validate-t-end), the operating point "
                   "(another level or amplitude than the estimation record's), the initial state "
                   "(--validate-x0), the delay, or a structure that misses something")
# the same advice in the options of `heli-id validate`, which has no --validate-* options
VALIDATE_HINT = ("check the window (--t-start/--t-end), the operating point (another level or "
                 "amplitude than the estimation record's), the initial state (--x0), the delay, "
                 "or a structure that misses something")


@dataclass(kw_only=True, frozen=True)
class ValidationRecord:
    """Fit % and RMSE of a model simulated on one validation record."""

    file: str
    window: tuple[float, float]
    x0: str
    fit_percent: float | dict[str, float]
    rmse: float | dict[str, float]
    units: dict[str, str] = field(default_factory=dict)   # the RMSE's unit per output
    #: what the fit % is of ("simulation", a grey-box horizon's predictions); '' unsaid
    kind: str = ""
    #: per output, where the measured output rests while the model moves it
    #: (:mod:`heli_id.solvers.rests`); said as a warning, not stored in the file
    held: dict[str, list] = field(default_factory=dict, compare=False)

    def to_json(self) -> dict[str, Any]:
        def plain(v):
            return {k: float(x) for k, x in v.items()} if isinstance(v, dict) else float(v)

        return {"file": self.file, "window": [float(self.window[0]), float(self.window[1])],
                "x0": self.x0, "fit_percent": plain(self.fit_percent), "rmse": plain(self.rmse),
                **({"rmse_unit": dict(self.units)} if self.units else {}),
                **({"fit_percent_kind": self.kind} if self.kind else {})}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "ValidationRecord":
        """The record of a ``diagnostics.validation`` entry (non-finite numbers may come as
        the strings "nan", "inf")."""
        def num(v):
            return {k: float(x) for k, x in v.items()} if isinstance(v, Mapping) else float(v)

        return cls(file=str(d["file"]), window=(float(d["window"][0]), float(d["window"][1])),
                   x0=str(d["x0"]), fit_percent=num(d["fit_percent"]), rmse=num(d["rmse"]),
                   units={str(k): str(v) for k, v in (d.get("rmse_unit") or {}).items()},
                   kind=str(d.get("fit_percent_kind") or ""))

    def _units_by_output(self) -> dict[str, str]:
        """The RMSE's units keyed as :meth:`by_output` keys (a one-output record: '')."""
        if isinstance(self.rmse, dict):
            return dict(self.units)
        return {"": next(iter(self.units.values()), "")}

    def by_output(self, what: str = "fit_percent") -> dict[str, float]:
        """``fit_percent`` (or ``rmse``) keyed by output; a one-output record's key is ''."""
        v = getattr(self, what)
        return dict(v) if isinstance(v, dict) else {"": float(v)}

    def text(self, units: Mapping[str, str] | None = None) -> str:
        """One line for the terminal: the file, window, x0, and fit % and RMSE per output."""
        fp, rm = self.by_output(), self.by_output("rmse")
        units = units or self._units_by_output()
        parts = [f"{(k + ' ') if k else ''}fit {fp[k]:.2f} %, RMSE {rm[k]:.4g}"
                 + (f" {(units or {}).get(k, '')}" if (units or {}).get(k) else "") for k in fp]
        kind = f" ({self.kind})" if self.kind and self.kind != "simulation" else ""
        return (f"validation on {self.file} [{self.window[0]:.6g} s, {self.window[1]:.6g} s], "
                f"x0 {self.x0}{kind}: " + "; ".join(parts))


def validation_record(*, file: str, t: np.ndarray, y: Mapping[str, np.ndarray],
                      yhat: Mapping[str, np.ndarray], x0: str, single: bool,
                      units: Mapping[str, str] | None = None,
                      kind: str = "") -> ValidationRecord:
    """The record of one validation: fit % and RMSE per output of ``y`` (measured) against
    ``yhat`` (simulated), over the times ``t``; ``single``: plain numbers (one output);
    ``units``: each output's unit (the RMSE's; '1' or '' for none); ``kind``: what the fit %
    is of, when said."""
    names = list(y)
    if not names:
        raise ValueError("validation_record: no outputs")
    if set(names) != set(yhat):
        raise ValueError(f"validation_record: measured outputs {names} and simulated ones "
                         f"{list(yhat)} differ")
    if single and len(names) != 1:
        raise ValueError(f"validation_record: single=True with {len(names)} outputs")
    t = np.asarray(t, float)
    fp = {k: _fit_percent(y[k], yhat[k]) for k in names}
    rm = {k: rmse(y[k], yhat[k]) for k in names}
    un = {k: str(u) for k, u in (units or {}).items() if k in names and u not in ("", "1")}
    held = {k: h for k in names if (h := held_stretches(t, y[k], yhat[k]))}
    if single:
        return ValidationRecord(file=file, window=(float(t[0]), float(t[-1])), x0=x0,
                                fit_percent=fp[names[0]], rmse=rm[names[0]], units=un,
                                kind=kind, held=held)
    return ValidationRecord(file=file, window=(float(t[0]), float(t[-1])), x0=x0,
                            fit_percent=fp, rmse=rm, units=un, kind=kind, held=held)


def held_warnings(records: Sequence[ValidationRecord],
                  windows: str = "--validate-t-start/--validate-t-end") -> list[str]:
    """One warning per validation record and output that rests where the model moves it
    (``windows``: the options that choose the window, in the command that prints it)."""
    out = []
    for r in records:
        for k, held in r.held.items():
            unit = r.units.get(k, "")
            out.append(f"{r.file}: {(k + ': ') if k else ''}"
                       + held_text(held, unit, r.window[1] - r.window[0], windows))
    return out


def carry_over_warnings(estimation_fit: float | Mapping[str, float] | None,
                        records: Sequence[ValidationRecord],
                        points: float = CARRY_OVER_POINTS,
                        hint: str = CARRY_OVER_HINT,
                        windows: str = "--validate-t-start/--validate-t-end") -> list[str]:
    """One warning per validation record and output whose fit % lies more than ``points``
    below the estimation fit of that output (``estimation_fit``: a number for a one-output
    model, else keyed by output; None: unknown), naming what to check (``hint``: in the
    options of the command that prints it); then the records' held stretches
    (:func:`held_warnings`; ``windows``: that command's window options)."""
    if estimation_fit is None:
        return held_warnings(records, windows)
    est = dict(estimation_fit) if isinstance(estimation_fit, Mapping) else \
        {"": float(estimation_fit)}
    out = []
    for r in records:
        fp = r.by_output()
        if set(fp) == {""} and len(est) == 1:        # one output: names need not match
            fp = {next(iter(est)): fp[""]}
        low = [(k, est[k], v) for k, v in fp.items()
               if k in est and np.isfinite(v) and np.isfinite(est[k]) and v < est[k] - points]
        if low:
            said = ", ".join(f"{(k + ' ') if k else ''}{v:.1f} % against {e:.1f} % on the "
                             "estimation record" for k, e, v in low)
            out.append(f"the model does not carry over to {r.file}: {said}; {hint}")
    return out + held_warnings(records, windows)


def validation_lines(records: list[dict]) -> list[str]:
    """The terminal lines of ``diagnostics.validation`` entries."""
    return [ValidationRecord.from_json(r).text() for r in records]
