"""The grey-box engine: problem records, RK4 sensitivities, compiled loops, Levenberg-Marquardt, multiple shooting and the engine joining them."""

from heli_id.solvers.greybox.problem import GreyBoxProblem, GreyBoxRecord  # noqa: F401
from heli_id.solvers.greybox.engine import Engine, GreyBoxFit, fit_greybox  # noqa: F401
