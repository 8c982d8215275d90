"""The fit measures every kind reports, written once.

    fit % = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖)        (MATLAB ``compare``; NaN for a constant y)
    RMSE  = √(mean((y − ŷ)²))                  (in the output's unit)

:func:`fit_percent_columns` takes the residuals and the deviations from the mean as given,
column by column, so that a fit over several records can take each record's own mean.
"""

from __future__ import annotations

import numpy as np


def fit_percent_columns(residual: np.ndarray, deviation: np.ndarray) -> np.ndarray:
    """100·(1 − ‖r‖/‖d‖) per column (NaN where ‖d‖ = 0)."""
    den = np.linalg.norm(np.asarray(deviation, float), axis=0)
    num = np.linalg.norm(np.asarray(residual, float), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / np.where(den > 0, den, 1.0)), np.nan)


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """The fit % of one signal (NaN when y is constant)."""
    y = np.asarray(y, float)
    yhat = np.asarray(yhat, float)
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den))


def rmse(y: np.ndarray, yhat: np.ndarray) -> float:
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    return float(np.sqrt(np.mean((y - yhat) ** 2)))
