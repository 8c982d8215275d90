"""Fitting core: linear and nonlinear least squares returning one :class:`FitResult`,
identifiability analysis, residual tests and the steady-state detector.

Every backend (the linear solver, scipy's Levenberg-Marquardt / trust-region reflective,
and later the CasADi grey-box engine) returns the same :class:`FitResult`.
"""

from heli_id.fitting.result import FitResult
from heli_id.fitting.linear import linear_lsq
from heli_id.fitting.nonlinear import nonlinear_lsq, deterministic_starts
from heli_id.fitting.steady import SteadyLevel, find_steady_levels

__all__ = ["FitResult", "linear_lsq", "nonlinear_lsq", "deterministic_starts",
           "SteadyLevel", "find_steady_levels"]
