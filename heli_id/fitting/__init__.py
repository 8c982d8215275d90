"""Fitting core, shared by every rig's experiments.

- ``result``, ``linear``, ``nonlinear``, ``greybox``: least squares (linear, scipy's
  Levenberg-Marquardt / trust-region reflective, the CasADi grey-box engine), every backend
  returning the same :class:`FitResult`; ``arx`` the ARX regressions;
- ``identifiability``, ``profiles``: what the data determine, and the cost along each parameter;
- ``uncertainty``: the delta method, block-mean and Newey-West standard errors;
- ``residuals``: fit %, whiteness and input cross-correlation tests;
- ``steady``, ``oscillation``, ``noise``: settled levels of staircases, free oscillations
  (dominant period, maxima, damped sinusoid), and robust noise levels.
"""

from heli_id.fitting.result import FitResult
from heli_id.fitting.linear import linear_lsq
from heli_id.fitting.nonlinear import nonlinear_lsq, deterministic_starts
from heli_id.fitting.signals.steady import SteadyLevel, find_steady_levels

__all__ = ["FitResult", "linear_lsq", "nonlinear_lsq", "deterministic_starts",
           "SteadyLevel", "find_steady_levels"]
