"""The grey-box engine: problem records, RK4 sensitivities, compiled loops, Levenberg-Marquardt, multiple shooting and the engine joining them."""

from heli_id.fitting.greybox.problem import GreyBoxProblem, GreyBoxRecord  # noqa: F401
from heli_id.fitting.greybox.engine import Engine, GreyBoxFit, fit_greybox  # noqa: F401
