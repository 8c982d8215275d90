"""GreyBoxRecord, GreyBoxProblem:
split out of :mod:`heli_id.solvers.greybox.engine` (issue 26)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np


@dataclass
class GreyBoxRecord:
    """One record: uniform times t (N), inputs u (N×nu), measured outputs y (N×ny)."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x0: np.ndarray                       # initial state guess (all states)
    x0_free: Sequence[bool]              # which initial states are estimated
    label: str = ""

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


@dataclass
class GreyBoxProblem:
    """What to fit. ``param_names`` name the model's p vector; ``fit`` the fitted subset with
    starting values; ``local`` those of them that take one value per record."""

    f: Any                               # casadi Function (x, u, p) -> xdot (first output)
    h: Any                               # casadi Function (x, u, p) -> y
    param_names: Sequence[str]
    values: dict[str, float]             # fixed values and starting values
    fit: Sequence[str]
    units: dict[str, str]
    records: list[GreyBoxRecord]
    local: Sequence[str] = ()
    lower: dict[str, float] = field(default_factory=dict)
    upper: dict[str, float] = field(default_factory=dict)
    state_names: Sequence[str] = ()
    state_units: Sequence[str] = ()
    output_names: Sequence[str] = ()
    x0_lower: np.ndarray | None = None    # bounds on the initial states (nx), or None
    x0_upper: np.ndarray | None = None
    output_weights: np.ndarray | None = None
    substeps: int = 1
    upstream_se: dict[str, float] = field(default_factory=dict)   # fixed params' stderrs

    def weights(self) -> np.ndarray:
        """The output weights w (ny), ones when none are given: residuals are w ⊙ (ŷ − y)."""
        ny = self.records[0].y.shape[1]
        return np.ones(ny) if self.output_weights is None else \
            np.asarray(self.output_weights, float)
