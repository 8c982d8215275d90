"""Virtual Quanser 3-DOF helicopter: logs of every Quanser experiment with known truth.

The model is :mod:`heli_id.models.quanser` with the course geometry, a motor force constant,
a small thrust dead band and light damping; the arm rests on the table at a true elevation
e_rest (the encoders are zeroed there, so e = encoder + e_offset with e_offset = e_rest).
Encoders: elevation 4096, pitch 4096, travel 8192 counts per revolution. IMU: accelerometer
g·[sin e, cos e·sin p, cos e·cos p] and gyro rates (Euler rates through T⁻¹), each with a bias,
white noise, first-order correlated noise and, with the motors running, rotor vibration lines
at 80 Hz and 190 Hz; sampled at its own rate and held between updates. Closed-loop logs use a
PD controller (elevation, pitch, and travel through pitch).
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.constants import GRAVITY

from heli_id.io.params import Parameter, ParameterSet
from heli_id.virtual import Folder
from heli_id.models import quanser

VIBRATION_HZ = (80.0, 190.0)


def draw_truth(seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    g = dict(quanser.COURSE_GEOMETRY)
    t = {**g, "g": GRAVITY, "K_f": 0.133 * (1 + 0.1 * (2 * rng.random() - 1)),
         "V_dz": 0.3 + 0.3 * rng.random(), "B_p": 0.004, "B_lambda": 0.03,
         "e_rest": -0.5 + 0.05 * (2 * rng.random() - 1)}
    # the real arm is lighter than its point masses say (both reports): J_e below the geometry's
    pm = quanser.point_mass_inertias(t)
    t["J_e"] = pm["J_e"] * (0.3 + 0.1 * rng.random())
    t["B_e"] = 0.08 * t["J_e"] * (1 + 0.3 * rng.random())     # ζ ≈ 0.05-0.1 at the test levels
    return quanser.complete(t)


def quantise(x, counts):
    q = 2 * math.pi / counts
    return np.round(x / q) * q


def simulate(truth, t, controller=None, v_const=None, x0=None, table=True):
    """Closed loop (controller(x_meas, k) -> (vf, vb)) or constant voltages; table contact."""
    F = quanser.step(float(t[1] - t[0]))
    p = quanser.param_vector(truth)
    x = np.zeros(6) if x0 is None else np.array(x0, float)
    if controller is None:
        return _open_loop(F, p, truth["e_rest"] if table else None, x, t.size, v_const)
    X = np.empty((t.size, 6))
    V = np.empty((t.size, 2))
    for k in range(t.size):
        X[k] = x
        if controller is not None:
            u = controller(x, k)
        else:
            u = v_const(k)
        u = np.clip(u, -24, 24)
        V[k] = u
        x = np.array(F(x, u, p)).ravel()
        if table and x[1] < truth["e_rest"]:
            x[1], x[4] = truth["e_rest"], max(x[4], 0.0)
    return X, V


def _open_loop(F, p, e_rest, x0, n: int, v_const):
    """The voltages known beforehand: the same steps as the loop in :func:`simulate` (the
    arm stopped by the table: e held at e_rest, its rate no longer downwards), all n of them
    in one CasADi call (``mapaccum``) rather than n calls from Python."""
    V = np.clip(np.array([v_const(k) for k in range(n)], float).reshape(n, 2), -24, 24)
    return quanser.open_loop(F, p, x0, V, e_rest), V


def pd_controller(truth, e_ref, lam_ref=lambda k: 0.0):
    vs0 = quanser.gains(truth)["V_s0"] + 2 * truth["V_dz"]

    def ctrl(x, k):
        p, e, lam, dp, de, dl = x
        vs = vs0 + 30.0 * (e_ref(k) - e) - 15.0 * de
        p_ref = float(np.clip(0.5 * (lam - lam_ref(k)) + 1.0 * dl, -0.3, 0.3))
        vd = 20.0 * (p_ref - p) - 5.0 * dp
        return np.array([(vs + vd) / 2, (vs - vd) / 2])
    return ctrl


def imu(truth, t, X, rng, rate_hz, running):
    p, e = X[:, 0], X[:, 1]
    g = truth["g"]
    acc = g * np.column_stack([np.sin(e), np.cos(e) * np.sin(p), np.cos(e) * np.cos(p)])
    rates = X[:, 3:6]
    sp, cp, te, ce = np.sin(p), np.cos(p), np.tan(e), np.cos(e)
    T = np.zeros((t.size, 3, 3))
    T[:, 0, 0] = 1; T[:, 0, 1] = sp * te; T[:, 0, 2] = cp * te
    T[:, 1, 1] = cp; T[:, 1, 2] = -sp
    T[:, 2, 1] = sp / ce; T[:, 2, 2] = cp / ce
    gyro = np.linalg.solve(T, rates[:, :, None])[:, :, 0]
    bias_g = np.array([0.01, -0.02, 0.015])
    bias_a = np.array([0.05, -0.03, 0.08])
    n = t.size

    def ar1(sigma, tau):
        """First-order correlated noise x_k = a·x_{k−1} + w_k, x_0 = 0, stationary σ."""
        from scipy.signal import lfilter

        a = math.exp(-(t[1] - t[0]) / tau)
        w = rng.standard_normal((n, 3)) * sigma * math.sqrt(1 - a * a)
        w[0] = 0.0
        return lfilter([1.0], [1.0, -a], w, axis=0)
    gyro = gyro + bias_g + 0.004 * rng.standard_normal((n, 3)) + ar1(0.002, 0.2)
    acc = acc + bias_a + 0.03 * rng.standard_normal((n, 3)) + ar1(0.01, 0.2)
    if running:
        for f, ag, aa in ((VIBRATION_HZ[0], 0.02, 0.3), (VIBRATION_HZ[1], 0.012, 0.2)):
            ph = rng.uniform(0, 2 * math.pi, 6)
            gyro += ag * np.sin(2 * math.pi * f * t[:, None] + ph[:3])
            acc += aa * np.sin(2 * math.pi * f * t[:, None] + ph[3:])
    # sampled at the IMU rate, held in between
    step = max(1, int(round(1.0 / (rate_hz * (t[1] - t[0])))))
    idx = (np.arange(n) // step) * step
    return gyro[idx], acc[idx]


def encoders(truth, X):
    return (quantise(X[:, 1] - truth["e_rest"], 4096), quantise(X[:, 0], 4096),
            quantise(X[:, 2], 8192))


def _imu_columns(gy, ac) -> dict:
    return {**{f"gyro_{c}": gy[:, i] for i, c in enumerate("xyz")},
            **{f"acc_{c}": ac[:, i] for i, c in enumerate("xyz")}}


def _rest_log(tr, rng, rest):
    """At rest on the table, IMU on (encoder-offset)."""
    t = np.arange(0, 5, 0.005)
    X = np.tile(rest, (t.size, 1))
    el, pi, tv = encoders(tr, X)
    return {"t": t, "elev": el, "pitch": pi, "travel": tv,
            **_imu_columns(*imu(tr, t, X, rng, 100, False))}


def _hover_log(tr):
    """Closed loop at e = 0, starting lifted (hover)."""
    t = np.arange(0, 30, 0.005)
    X, V = simulate(tr, t, pd_controller(tr, lambda k: 0.0), x0=[0, -0.05, 0, 0, 0, 0])
    el, pi, tv = encoders(tr, X)
    return {"t": t, "v_f": V[:, 0], "v_b": V[:, 1], "elev": el, "pitch": pi, "travel": tv}


def _step_logs(tr, rest):
    """Open-loop steps of both motors to one voltage each (elevation-static, -dynamics); below
    the runaway point: the swing from the table must not pass +|e_target| (the point-mass
    balance has no stable equilibrium above the horizontal). Yields (name, columns, v)."""
    vs0 = quanser.gains(tr)["V_s0"]
    for e_target in (-0.42, -0.37, -0.32, -0.27):
        v = (2 * tr["V_dz"] + vs0 * math.cos(e_target)) / 2
        t = np.arange(0, 90, 0.005)
        X, V = simulate(tr, t, v_const=lambda k, v=v: np.array([v, v]) if t[k] >= 1.4 else
                        np.zeros(2), x0=rest)
        el, _, _ = encoders(tr, X)
        yield f"elev_{int(round(-e_target * 100)):02d}.csv", {"t": t, "elev": el}, v


def _flight_log(tr, rng):
    """Closed-loop flight: elevation reference a ±0.15 rad square wave every 5 s, travel
    ±0.4 rad every 8 s (so that pitch moves too), IMU at 100 Hz."""
    t = np.arange(0, 40, 0.005)

    def ref(k):
        return 0.15 * (1 if (t[k] // 5) % 2 == 0 else -1)

    def lref(k):
        return 0.4 * (1 if (t[k] // 8) % 2 == 0 else -1)
    X, V = simulate(tr, t, pd_controller(tr, ref, lref), x0=[0, 0, 0, 0, 0, 0])
    el, pi, tv = encoders(tr, X)
    return {"t": t, "v_f": V[:, 0], "v_b": V[:, 1], "elev": el, "pitch": pi, "travel": tv,
            **_imu_columns(*imu(tr, t, X, rng, 100, True))}


def _imu_log(tr, rng, rest, running: bool):
    """IMU at 1 kHz: still, or hovering with the motors on (imu-noise)."""
    t = np.arange(0, 4, 0.001)
    if running:
        X, _ = simulate(tr, t, pd_controller(tr, lambda k: 0.0), x0=[0, 0, 0, 0, 0, 0])
    else:
        X = np.tile(rest, (t.size, 1))
    return {"t": t, **_imu_columns(*imu(tr, t, X, rng, 1000, running))}


def truth_set(tr, geom, rig_id: str) -> ParameterSet:
    truth = {k: tr[k] for k in ("K_f", "V_dz", "B_p", "B_e", "B_lambda", "J_p", "J_e", "J_lambda")}
    truth.update(quanser.gains(tr))
    truth["V_hover"] = truth["V_s0"] + 2 * tr["V_dz"]     # applied at hover: dead band included
    truth["e_offset"] = tr["e_rest"]
    params = {k: Parameter(float(v), quanser.UNITS.get(k, ""), None, "virtual-rig")
              for k, v in {**truth, **geom}.items()}
    return ParameterSet(params, {}, rig_id, "quanser",
                        [{"experiment": "virtual-rig", "options": {
                            "note": "truth of the simulated Quanser rig; imu gyro bias [0.01, "
                                    "-0.02, 0.015] rad/s, white noise 0.004 rad/s, acc 0.03 m/s^2; "
                                    "vibration 80 and 190 Hz with the motors on"}}])


def generate(out, seed: int = 1, rig_id: str | None = None) -> dict[str, str]:
    """Write every Quanser experiment's log and ``truth.toml`` into ``out``."""
    rig_id = rig_id or f"quanser-seed{seed}"
    tr = draw_truth(seed)
    rng = np.random.default_rng(seed + 500)
    geom = {k: tr[k] for k in quanser.GEOMETRY_KEYS}
    folder = Folder(out, {"rig": rig_id, "source": f"heli-id virtual Quanser 3-DOF, seed {seed}",
                          **geom})
    put = folder.put

    rest = np.array([0, tr["e_rest"], 0, 0, 0, 0])
    put("rest.csv", _rest_log(tr, rng, rest),
        {"experiment": "encoder-offset: arm resting on the table"})
    put("hover.csv", _hover_log(tr), {"experiment": "hover: closed loop at e = 0"})
    for name, cols, v in _step_logs(tr, rest):
        put(name, cols, {"experiment": "elevation-static: both motors stepped to one voltage at "
                                       "t = 1.4 s", "v_f": round(v, 4), "v_b": round(v, 4)})
    put("flight.csv", _flight_log(tr, rng),
        {"experiment": "flight-dynamics / kalman-tune: closed loop, square-wave elevation"})
    for name, running in (("imu_still.csv", False), ("imu_running.csv", True)):
        put(name, _imu_log(tr, rng, rest, running),
            {"experiment": f"imu-noise: {'motors running at hover' if running else 'still'}",
             "motors": running})
    folder.truth(truth_set(tr, geom, rig_id))
    return folder.files
