"""The Quanser 3-DOF helicopter in the lab reports' structure (spec/rigs-3dof.md), in the
combinations a log can identify: with Vs = Vf + Vb, Vd = Vf − Vb [V],

    pitch''  = K1·Vd − d_p·pitch'                   K1 = lp·Kf/Jp
    elev''   = K_g·cos(elev) + K2·Vs·cos(pitch) − d_e·elev'
                                                    K_g = g·(mc·lc − 2·mp·lh)/Je, K2 = lh·Kf/Je
    travel'' = K_l·Vs·cos(elev)·sin(pitch) − d_l·travel'
                                                    K_l = −lh·Kf/Jλ

(the physical Kf, J's and lengths cannot be told apart from a log: only these ratios). The
start values are the course geometry's point-mass ones with Kf = 0.133 N/V; the dampings
start at zero. At hover, V_s0 = −K_g/K2 and K3 = K_l·V_s0. The signs are the physics':
thrust lifts (K2 > 0) and pitches the front up (K1 > 0), a positive pitch turns the travel
negative (K_l < 0), and without thrust the arm falls (K_g < 0, so that V_s0 > 0); the bounds
keep a fit from a mirror solution with every sign flipped, which an output-error fit of a
closed-loop log can otherwise fall into.

Held at the values the other experiments measured (0 when none is given):
e_offset (fit encoder-offset; the logged elevation is the encoder's, the model's is that plus
e_offset), and the thrust dead band V_dz and balance angle e_c (fit elevation-static, when its
data prefer them): Vf, Vb above count from V_dz beyond 0 V, and gravity acts as
K_g·cos(elev − e_c).
"""

import casadi as ca

RIG_KIND = "quanser"
STATES = ["pitch", "elev", "travel", "pitch_rate", "elev_rate", "travel_rate"]
STATE_UNITS = ["rad", "rad", "rad", "rad/s", "rad/s", "rad/s"]
INPUTS = ["v_f", "v_b"]
OUTPUTS = ["pitch", "elev", "travel"]
PARAMETERS = {
    "K1": {"value": 0.528, "lower": 0.0, "unit": "1/(V*s^2)"},
    "K_g": {"value": -0.638, "upper": 0.0, "unit": "1/s^2"},
    "K2": {"value": 0.0849, "lower": 0.0, "unit": "1/(V*s^2)"},
    "K_l": {"value": -0.0815, "upper": 0.0, "unit": "1/(V*s^2)"},
    "d_p": {"value": 0.0, "lower": 0.0, "unit": "1/s"},
    "d_e": {"value": 0.0, "lower": 0.0, "unit": "1/s"},
    "d_l": {"value": 0.0, "lower": 0.0, "unit": "1/s"},
    # the logged elevation is the encoder's, zeroed with the arm on the table: the model's
    # elevation is that plus e_offset (fit encoder-offset gives it; held, 0 when not given)
    "e_offset": {"value": 0.0, "fixed": True, "unit": "rad"},
    # fit elevation-static gives these two when its data prefer them (held; 0 when not given):
    # thrust begins V_dz beyond 0 V on each motor, and the arm balances at e_c
    "V_dz": {"value": 0.0, "fixed": True, "unit": "V"},
    "e_c": {"value": 0.0, "fixed": True, "unit": "rad"},
}


def ode(x, u, p):
    pitch, elev, travel, dp, de, dl = (x[i] for i in range(6))
    vf, vb = (ca.sign(v) * ca.fmax(ca.fabs(v) - p["V_dz"], 0) for v in (u[0], u[1]))
    vs, vd = vf + vb, vf - vb
    ddp = p["K1"] * vd - p["d_p"] * dp
    dde = p["K_g"] * ca.cos(elev - p["e_c"]) + p["K2"] * vs * ca.cos(pitch) - p["d_e"] * de
    ddl = p["K_l"] * vs * ca.cos(elev) * ca.sin(pitch) - p["d_l"] * dl
    return ca.vertcat(dp, de, dl, ddp, dde, ddl)


def output(x, u, p):
    return ca.vertcat(x[0], x[1] - p["e_offset"], x[2])
