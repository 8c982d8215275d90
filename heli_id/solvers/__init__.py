"""The solver core, shared by every rig's experiments and every model kind; it belongs to no
kind.

- ``result``, ``linear``, ``nonlinear``, ``lm``, ``greybox``: least squares (linear, the
  project's Levenberg-Marquardt with an active set for bounds — not scipy's, whose import
  alone costs more than the fits —, the CasADi grey-box engine with exact sensitivities),
  every backend returning the same :class:`FitResult`;
- ``jacobian``: the one numerical Jacobian (finite differences); ``metrics``: fit % and RMSE;
- ``recursion``, ``compiled``: the compiled linear recursions and kernels the fits share;
- ``identifiability``, ``profiles``: what the data determine, and the cost along each parameter;
- ``uncertainty``: the delta method, block-mean and Newey-West standard errors;
- ``residuals``: whiteness and input cross-correlation tests; ``validation_records``: how a
  model does on a record it was not fitted to;
- ``steady``, ``oscillation``, ``noise``: settled levels of staircases, free oscillations
  (dominant period, maxima, damped sinusoid), and robust noise levels.
"""

from heli_id.solvers.result import FitResult
from heli_id.solvers.linear import linear_lsq
from heli_id.solvers.nonlinear import nonlinear_lsq, deterministic_starts
from heli_id.solvers.signals.steady import SteadyLevel, find_steady_levels

__all__ = ["FitResult", "linear_lsq", "nonlinear_lsq", "deterministic_starts",
           "SteadyLevel", "find_steady_levels"]
