"""The Humusoft CE150 in the standard position (spec/ce150.md), as a model file: the one
definition of :mod:`heli_id.models.ce150` (two first-order lags per motor, the reaction
torque's lead-lag, gravity, gyroscopic coupling), its 20 parameters by name. The encoder
calibration is fixed at the manual's typical values (a parameter file gives the rig's own); every other
parameter starts at its typical value, physical ones kept positive.
"""

import casadi as ca

from heli_id.models import ce150 as _ce150

RIG_KIND = "ce150"
STATES = list(_ce150.STATES)
STATE_UNITS = list(_ce150.STATE_UNITS)
INPUTS = list(_ce150.INPUTS)
OUTPUTS = list(_ce150.OUTPUTS)
_CALIBRATION = ("k_elev", "y_elev0", "k_azim", "y_azim0")
_FREE_SIGN = ("K_gyro", "tau_gext")
PARAMETERS = {
    k: {"value": float(_ce150.TYPICAL[k]), "unit": _ce150.UNITS[k],
        **({"fixed": True} if k in _CALIBRATION else
           {} if k in _FREE_SIGN else {"lower": 0.0})}
    for k in _ce150.PARAMS
}
_DYN = _ce150.dynamics(_ce150.STANDARD)


def ode(x, u, p):
    return _DYN(x, u, ca.vertcat(*[p[k] for k in _ce150.PARAMS]), ca.DM.zeros(2))[0]


def output(x, u, p):
    return _DYN(x, u, ca.vertcat(*[p[k] for k in _ce150.PARAMS]), ca.DM.zeros(2))[1]
