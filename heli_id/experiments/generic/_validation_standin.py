"""Stand-in for issue 23's :mod:`heli_id.fitting.validation_records` (same signatures), used
by ``fit ss`` until that module is merged into main; then this file is deleted and the
imports point there."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_id.fitting.residuals import fit_percent as _fit_percent


@dataclass(frozen=True, kw_only=True)
class ValidationRecord:
    file: str
    window: tuple[float, float]
    x0: str
    fit_percent: Any           # number, or {output: number}
    rmse: Any

    def to_json(self) -> dict[str, Any]:
        return {"file": self.file, "window": [float(self.window[0]), float(self.window[1])],
                "x0": self.x0, "fit_percent": self.fit_percent, "rmse": self.rmse}


def validation_record(*, file: str, t, y: dict, yhat: dict, x0: str,
                      single: bool) -> ValidationRecord:
    fp = {k: _fit_percent(y[k], yhat[k]) for k in y}
    rm = {k: float(np.sqrt(np.mean((np.asarray(y[k]) - np.asarray(yhat[k])) ** 2))) for k in y}
    if single:
        (k,) = list(y)
        fp, rm = fp[k], rm[k]
    t = np.asarray(t, float)
    return ValidationRecord(file=file, window=(float(t[0]), float(t[-1])), x0=x0,
                            fit_percent=fp, rmse=rm)
