"""The parameter-file schema of the rig kinds (the keys of ``interface.md``): each rig
parameter's unit, and the parameters positive by their physics (the rest, offsets included,
take any sign). The rig models (:mod:`heli_id.models.ce150`, :mod:`heli_id.models.quanser`)
take their ``UNITS`` and ``POSITIVE`` from here; every parameter file read is checked against
them (:func:`heli_id.io.params.check_parameter`). Declared once, in the layer that reads the
files, so that reading a file needs no model."""

from __future__ import annotations

CE150_UNITS = {"k_elev": "MU/rad", "y_elev0": "MU", "k_azim": "MU/rad", "y_azim0": "MU",
               "tau_g": "N*m", "tau_gext": "N*m", "a1": "N*m/MU^2", "b1": "N*m/MU",
               "a2": "N*m/MU^2", "b2": "N*m/MU", "kappa1": "N*m/MU", "s1": "MU",
               "kappa2": "N*m/MU", "s2": "MU", "I_elev": "kg*m^2", "B_elev": "N*m*s",
               "I_azim": "kg*m^2", "B_azim": "N*m*s", "T1": "s", "n1": "1", "T2": "s", "n2": "1", "K_r": "N*m/MU",
               "T0r": "s", "Tpr": "s", "K_gyro": "N*m*s/(rad*MU)"}
CE150_POSITIVE = ("tau_g", "I_elev", "I_azim", "T1", "T2", "n1", "n2", "T0r", "Tpr")
# parameters that take one of a few whole numbers: the motor lag orders (the model's chain of
# first-order lags, motor-dynamics' --order)
CE150_LEVELS = {"n1": (1, 2), "n2": (1, 2)}

QUANSER_UNITS = {"K_f": "N/V", "l_c": "m", "l_h": "m", "l_p": "m", "m_c": "kg", "m_p": "kg",
                 "g": "m/s^2", "J_p": "kg*m^2", "J_e": "kg*m^2", "J_lambda": "kg*m^2",
                 "V_dz": "V", "B_p": "N*m*s", "B_e": "N*m*s", "B_lambda": "N*m*s", "V_s0": "V",
                 "V_hover": "V", "e_offset": "rad",
                 "K1": "1/(V*s^2)", "K2": "1/(V*s^2)", "K3": "1/s^2"}
QUANSER_POSITIVE = ("K_f", "l_c", "l_h", "l_p", "m_c", "m_p", "g", "J_p", "J_e", "J_lambda")


#: rig kind -> (units, positive parameters)
RULES: dict[str, tuple[dict[str, str], tuple[str, ...]]] = {
    "ce150": (CE150_UNITS, CE150_POSITIVE),
    "quanser": (QUANSER_UNITS, QUANSER_POSITIVE),
}
#: matrices that are covariances (the Quanser's IMU noise R_d, kalman-tune's Q_d): square,
#: symmetric, positive semi-definite
COVARIANCES = ("R_d", "Q_d")
#: rig kind -> {parameter: the whole numbers it may take}
LEVELS: dict[str, dict[str, tuple[int, ...]]] = {"ce150": CE150_LEVELS}
