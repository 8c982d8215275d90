"""Chapter 4's sampling rule as a decimation factor, and block means (one rule, used by
``fit tf`` and ``fit arx``).

The manual (chapter 4) takes the frequency ω_N where the Bode magnitude falls to 3 % of its
peak as the Nyquist frequency: sample at twice it, so the sampling period is at most
Ts = π/ω_N. A record sampled at T is decimated by the largest q with q·T ≤ π/ω_N, i.e.
q = ⌊π/(ω_N·T)⌋ (rounding could give a period above the rule's), between 1 and ``qmax``.
"""

from __future__ import annotations

import math

import numpy as np


def decimation_factor(omega_n: float, T: float, qmax: int) -> int:
    """q = ⌊π/(ω_N·T)⌋ within [1, qmax]: the longest period the rule allows."""
    return int(np.clip(math.floor(math.pi / (omega_n * T) + 1e-9), 1, max(qmax, 1)))


def block_means(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of q samples (a trailing partial block dropped)."""
    x = np.asarray(x, float)
    n = (x.size // q) * q
    return x[:n].reshape(-1, q).mean(axis=1)
