"""Robust noise level of a measured signal.

σ of white measurement noise from first differences, robust to the signal's own slow motion
and to outliers: σ = 1.4826·MAD(Δx)/√2 (the MAD of a normal variable is 0.6745·σ, and a
difference of two independent samples has variance 2σ²). For an encoder, the quantum q
(smallest step between distinct values) sets a floor q/√12. The MAD is written here in
numpy rather than taken from ``scipy.stats``, whose import alone costs most of a second.
"""

from __future__ import annotations

import math

import numpy as np

MAD_TO_SIGMA = 1.4826


def mad_sigma(x: np.ndarray) -> float:
    """1.4826·median(|x − median x|): σ of normal data, robust to outliers."""
    x = np.asarray(x, float)
    return MAD_TO_SIGMA * float(np.median(np.abs(x - np.median(x)))) if x.size else 0.0


def difference_sigma(x: np.ndarray) -> float:
    """White-noise σ from the first differences of x."""
    return mad_sigma(np.diff(np.asarray(x, float))) / math.sqrt(2.0)


def quantum(x: np.ndarray) -> float:
    """Smallest step between distinct values (an encoder's resolution), 0 if none."""
    v = np.unique(np.round(np.asarray(x, float), 12))
    if v.size < 2:
        return 0.0
    d = np.diff(v)
    d = d[d > 1e-12]
    return float(d.min()) if d.size else 0.0


def noise_level(x: np.ndarray) -> float:
    """σ of the measurement noise: the difference estimate, floored by the quantum's q/√12."""
    return max(difference_sigma(x), quantum(x) / math.sqrt(12), 1e-12)


def resolution(x: np.ndarray) -> float:
    """The resolution of a recorded signal: its quantum when it takes several values, else the
    last decimal place of its one value as stored (0, unknown, when that value is exactly 0
    or has more than 8 decimals: a value converted between units has no meaningful last
    digit)."""
    x = np.asarray(x, float)
    q = quantum(x)
    if q > 0 or x.size == 0 or x[0] == 0:
        return q
    text = np.format_float_positional(abs(float(x[0])), unique=True, trim="-")
    decimals = len(text.split(".")[1]) if "." in text else 0
    # a value converted between units (degrees to radians) has no meaningful last digit
    return 10.0 ** (-decimals) if decimals <= 8 else 0.0
