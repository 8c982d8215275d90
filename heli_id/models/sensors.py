"""The CE150's measurement model: incremental encoders with vibration noise.

4096 counts per revolution: with kψ = 1/π MU/rad a quantum of 2/4096 MU ≈ 0.088°; body
vibration noise is added before quantisation. Used by the virtual rig
(:mod:`heli_id.virtual.ce150`) and by the rig model's simulated measurements
(:mod:`heli_id.models.rig`).
"""

from __future__ import annotations

import math

import numpy as np

COUNTS_PER_REV = 4096


class Sensor:
    """Encoder quantisation with vibration noise; quantum in MU from the gain."""

    def __init__(self, rng, k: float, noise_counts: float = 0.6):
        self.rng = rng
        self.q = 2 * math.pi * k / COUNTS_PER_REV
        self.noise = noise_counts * self.q

    def __call__(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, float) + self.noise * self.rng.standard_normal(np.shape(y))
        return np.round(y / self.q) * self.q
