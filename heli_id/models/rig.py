"""The model builders behind ``heli-id model linearize``, ``simulate`` and ``sampling``: a
merged parameter file in, the CE150 model of :mod:`heli_id.models.ce150` out."""

from __future__ import annotations

import math

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_id.errors import InputError
from heli_id.report.figures import Figure, Series, Table
from heli_id.io.params import read_params
from heli_id.models import ce150

REQUIRED = {
    "standard": ("k_elev", "y_elev0", "k_azim", "tau_g", "a1", "b1", "a2", "b2", "I_elev",
                 "B_elev", "I_azim", "B_azim", "T1", "T2", "K_r", "T0r", "Tpr", "K_gyro"),
    "azimuth-fixed": ("k_elev", "y_elev0", "tau_g", "a1", "b1", "I_elev", "B_elev", "T1"),
    "elevation-fixed": ("k_azim", "tau_gext", "a2", "b2", "I_azim", "B_azim", "T2", "K_r",
                        "T0r", "Tpr"),
}
CONFIGS = ("standard", "azimuth-fixed", "elevation-fixed")


@dataclass
class RigModel:
    path: str
    values: dict[str, float]
    config: ce150.Config
    setup: str
    filled: list[str] = field(default_factory=list)


def load_rig(path: str | os.PathLike, setup: str = "standard", typical: bool = False,
             typical_hint: str = "pass typical=True") -> RigModel:
    """Read a merged parameter file for the model; missing parameters are an error naming
    them (``typical=True`` fills them from the manual's typical values, and says so;
    ``typical_hint`` says how the caller asks for that, as the command line's option)."""
    path = os.fspath(path)
    if setup not in CONFIGS:
        raise InputError(f"unknown configuration '{setup}' (choose {', '.join(CONFIGS)})")
    ps = read_params(path)
    what = not_a_ce150_file(ps, path)
    if what:
        raise InputError(what)
    vals, cfg = ce150.values_from(ps)
    missing = [k for k in REQUIRED[setup] if k not in vals]
    filled = []
    if missing:
        if not typical:
            raise InputError(f"{path}: the {setup} model needs {', '.join(missing)} (identify "
                             f"them, or {typical_hint} to take the manual's typical values)")
        for k in missing:
            vals[k] = ce150.TYPICAL[k]
        filled = missing
    vals.setdefault("y_azim0", 0.0)
    for k in ("I_elev", "I_azim", "T1", "T2", "Tpr", "tau_g"):
        if k in REQUIRED[setup] and not vals[k] > 0:
            raise InputError(f"{path}: parameter '{k}' must be positive (is {vals[k]})")
    cfg = ce150.Config(n1=cfg.n1, n2=cfg.n2, fix_azim=setup == "azimuth-fixed",
                       fix_elev=setup == "elevation-fixed", inclined=setup == "elevation-fixed")
    return RigModel(path, vals, cfg, setup, filled)


def not_a_ce150_file(ps, path: str) -> str:
    """Why a parameter file of another rig cannot give the CE150 model, and what to do
    instead ("" when its rig is the CE150, or unsaid). A model kind's file is told apart by
    its kind (:func:`heli_id.kinds.rig.common.not_a_rig_file`)."""
    if ps.rig_kind not in (None, "ce150", "unknown"):
        hint = (" (validate, simulate and model linearize take it as it is, the Quanser "
                "model)" if ps.rig_kind == "quanser" else "")
        return f"{path}: a '{ps.rig_kind}' parameter file, not a CE150 one{hint}"
    return ""


def quanser_values(ps, path: str) -> dict[str, float]:
    """The values of a Quanser parameter file the model takes (:func:`heli_id.models.quanser.
    complete` fills the rest: point-mass inertias, no damping, dead band or offsets), refused
    in one line when it lacks K_f or the geometry (the reader checks their signs)."""
    from heli_id.models import quanser

    vals = {k: p.value for k, p in ps.parameters.items()}
    missing = [k for k in quanser.GEOMETRY_KEYS + ("K_f",) if k not in vals]
    if missing:
        raise InputError(f"{path}: the Quanser model needs {', '.join(missing)} (hover or "
                         "elevation-static with the geometry writes them)")
    return vals


def linearize_quanser(path: str) -> dict[str, Any]:
    """The Quanser model of a parameter file linearised at hover (p = e = 0): A, B, C, D with
    the encoder angles as outputs, the K-form gains, poles and transfer functions."""
    from heli_id.models import linear as lin
    from heli_id.models import quanser

    res = quanser.linearize(quanser_values(read_params(path), path))
    A, B = res["A"], res["B"]
    C = np.zeros((3, 6))
    C[0, 0] = C[1, 1] = C[2, 2] = 1.0
    D = np.zeros((3, 2))
    outputs = ["pitch", "elev", "travel"]
    transfer = {}
    for i, y in enumerate(outputs):
        for j, u in enumerate(quanser.INPUTS):
            tf = lin.channel_tf(A, B, C, D, i, j)
            transfer[f"{y}/{u}"] = {"num": tf["num"], "den": tf["den"],
                                    "poles": lin.poles_list(tf["poles"]),
                                    "zeros": lin.poles_list(tf["zeros"]),
                                    "static_gain": lin.static_gain(tf)}
    return {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(),
            "states": list(quanser.STATES), "inputs": list(quanser.INPUTS), "outputs": outputs,
            "setpoint": {"pitch": 0.0, "elev": 0.0, "v_f": float(res["u0"][0]),
                         "v_b": float(res["u0"][1]), "V_s0": res["V_s0"]},
            "poles": lin.poles_list(np.linalg.eigvals(A)), "transfer": transfer,
            "gains": {"K1": res["K1"], "K2": res["K2"], "K3": res["K3"]}}


def typical_text(rig: RigModel) -> str:
    """What ``typical=True`` filled in, with values and units ("" when nothing)."""
    if not rig.filled:
        return ""
    return (f"the manual's typical values for what {rig.path} lacks: " + ", ".join(
        f"{k} = {rig.values[k]:.4g} {ce150.UNITS[k]}".rstrip() for k in rig.filled))


def rig_kind(path: str) -> str | None:
    return read_params(path).rig_kind


def check_setpoint(elev: float | None = None, u1: float | None = None) -> None:
    """The setpoint of ``model linearize`` and ``sampling``: ``elev`` [rad] within ±π/2 (past
    it the beam is over the top, no equilibrium of the rig) or ``u1`` [MU] within the ±1 MU
    saturation, finite numbers; one line naming the option otherwise."""
    for key, v, high, unit in (("elev", elev, math.pi / 2, "rad"), ("u1", u1, 1.0, "MU")):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not abs(v) < high + (key == "u1") * 1e-12):
            raise InputError(f"--{key} {v!r}: a setpoint {key} is a number within ±{high:.4g} "
                             f"{unit}")


def linearize(rig: RigModel, elev: float | None = None, u1: float | None = None) -> dict[str, Any]:
    """The CE150 linearised at a setpoint (:func:`check_setpoint`)."""
    check_setpoint(elev, u1)
    if elev is None and u1 is None:
        u1 = 0.5
    res = dict(analyse(rig, elev, u1).summary)
    if rig.filled:
        res["typical_values_used"] = rig.filled
    return res


def analyse(rig: RigModel, elev: float | None = None, u1: float | None = None):
    """:func:`heli_id.models.ce150.analyse` of the rig's values; a linearisation that is not
    finite refused in one line naming the file and the parameter out of range."""
    try:
        return ce150.analyse(rig.values, elev=elev, u1=u1, config=rig.config)
    except ce150.NotFinite as e:
        def finite(v):
            try:
                return bool(ce150.analyse(v, elev=elev, u1=u1, config=rig.config))
            except InputError:
                return False
        raise InputError(f"{rig.path}: {e}{out_of_range(rig, finite)}") from None


def save_mat(result: dict[str, Any], path: str) -> None:
    """The linear model as a MATLAB .mat file (A, B, C, D, names, setpoint)."""
    from scipy.io import savemat

    from heli_id.io.atomic import atomic_path

    data = {k: np.asarray(result[k], float) for k in ("A", "B", "C", "D")}
    data["states"] = np.array(result["states"], dtype=object)
    data["inputs"] = np.array(result["inputs"], dtype=object)
    data["outputs"] = np.array(result["outputs"], dtype=object)
    data["setpoint_elev"] = result["setpoint"]["elev"]
    data["setpoint_u"] = np.array([result["setpoint"]["u1"], result["setpoint"]["u2"]])
    with atomic_path(path) as tmp:
        savemat(tmp, data)


def simulate_file(rig: RigModel, inputs_path: str, *, noise: bool = False, seed: int = 0,
                  from_equilibrium: bool = False, columns=None,
                  var: str | None = None) -> dict[str, np.ndarray]:
    """:func:`simulate_record` on the first record of a CSV/HDF5/.mat of inputs."""
    from heli_id.io.load import load_records

    (rec,) = load_records(inputs_path, columns=columns, var=var)[:1]
    return simulate_record(rig, rec, noise=noise, seed=seed, from_equilibrium=from_equilibrium)


def simulate_record(rig: RigModel, rec, *, noise: bool = False, seed: int = 0,
                    from_equilibrium: bool = False) -> dict[str, np.ndarray]:
    """Simulate the rig on a record of inputs (t, u1[, u2]); outputs y_elev, y_azim and the
    states. Inputs are saturated to ±1 MU as the rig does; ``noise`` adds the encoder model."""
    t = rec.signal("t")
    if t.size < 2:
        raise InputError(f"{rec.label}: needs at least two samples")
    dt = np.diff(t)
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean() + 1e-9:
        raise InputError(f"{rec.label}: column 't' is not uniformly sampled")
    u1 = np.clip(rec.signal("u1"), -1, 1)
    u2 = np.clip(rec.signal("u2"), -1, 1) if rec.has("u2") else np.zeros_like(u1)
    x0 = None
    if from_equilibrium:
        eq = ce150.equilibrium(rig.values, u1=float(u1[0]), config=rig.config)
        x0 = eq["x"]
    U = np.column_stack([u1, u2])
    n = stiff_substeps(rig, t, U, x0)
    X, Y = ce150.simulate(rig.values, t, U, x0=x0, config=rig.config, substeps=n)
    if noise:
        from heli_id.models.sensors import Sensor

        rng = np.random.default_rng(seed)
        Y = np.column_stack([Sensor(rng, rig.values["k_elev"])(Y[:, 0]),
                             Sensor(rng, rig.values.get("k_azim", 1 / np.pi))(Y[:, 1])])
    out = {"t": t, "u1": u1, "u2": u2, "y_elev": Y[:, 0], "y_azim": Y[:, 1]}
    out.update({name: X[:, i] for i, name in enumerate(ce150.STATES)})
    return out


#: RK4 substeps in all that a simulation may take (about a minute's work at most)
MOST_SUBSTEPS = 20_000_000


def stiff_substeps(rig: RigModel, t, U, x0=None) -> int:
    """The RK4 substeps per sample the model's fastest dynamics need on this record
    (:func:`heli_id.models.ce150.substeps_for`, inputs held between samples); a model too
    stiff for that (more than :data:`MOST_SUBSTEPS` in all, or not finite) is refused in one
    line naming the file and the parameter out of range."""
    n = ce150.substeps_for(rig.values, t, U, x0, rig.config)
    if n * (len(t) - 1) <= MOST_SUBSTEPS:
        return int(n)
    dt = float(np.median(np.diff(t)))
    lam = ce150.fastest_rate(rig.values, x0, U, rig.config)
    what = ("its linearisation is not finite" if not math.isfinite(lam) else
            f"its fastest dynamics (|λ| = {lam:.3g} 1/s) need {n:.3g} RK4 substeps per "
            f"{dt:g} s sample, more than {MOST_SUBSTEPS:.3g} in all")
    culprit = out_of_range(rig, lambda v: ce150.substeps_for(v, t, U, x0, rig.config) * (
        len(t) - 1) <= MOST_SUBSTEPS)
    raise InputError(f"{rig.path}: the model cannot be simulated: {what}{culprit}")


def out_of_range(rig: RigModel, ok) -> str:
    """Which parameter puts the model out of range: ", I_elev = 1e-300 kg*m^2 is out of
    range (with the manual's typical value it is not)" for the parameters whose typical value
    alone makes ``ok(values)`` true ("" when none does)."""
    bad = [k for k in ce150.PARAMS if k in rig.values and rig.values[k] != ce150.TYPICAL[k]
           and ok({**rig.values, k: ce150.TYPICAL[k]})]
    if not bad:
        return ""
    return ": " + ", ".join(f"{k} = {rig.values[k]:.4g} {ce150.UNITS[k]}".rstrip()
                            for k in bad) + (" is" if len(bad) == 1 else " are") + \
        " out of range (with the manual's typical value it is not)"


def simulated_units() -> dict[str, str]:
    """The unit of each column :func:`simulate_record` gives (name -> unit)."""
    return {"t": "s", "u1": "MU", "u2": "MU", "y_elev": "MU", "y_azim": "MU",
            **dict(zip(ce150.STATES, ce150.STATE_UNITS))}


def sampling_document(rig: RigModel, analysis, command: str):
    """The sampling report: the rules per channel as a table, Bode and step plots."""
    import hashlib

    from heli_id.report.document import Document

    rows = []
    for key, r in analysis.summary["sampling"].items():
        rng = r.get("step_Ts_range_s", [float("nan")] * 2)
        rows.append([key, r.get("bode_Ts_s", float("nan")), rng[0], rng[1], r.get("note", "")])
    sp = analysis.summary["setpoint"]
    with open(rig.path, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    sections = [("Setpoint", [f"elev = {sp['elev']:.4g} rad, u1 = {sp['u1']:.4g} MU, "
                              f"u2 = {sp['u2']:.4g} MU ({rig.setup})"]),
                ("Inputs", [f"{rig.path}  sha256 {digest}"]), ("Reproduce with", [command])]
    rec = analysis.summary["recommended_sampling"]
    if rec:
        sections.insert(0, ("Recommended sampling period", [
            f"Ts = {rec['Ts_s']:g} s: every channel's bound holds; the tightest is "
            f"{rec['channel']} ({rec['rule']}: Ts <= {rec['bound_s']:.3g} s). The Bode plots "
            "mark the Nyquist frequency π/Ts, the step plots the rise time (10-90 %) and how "
            "many samples at this Ts it spans."]))
    if rig.filled:
        at = next(i for i, (head, _) in enumerate(sections) if head == "Setpoint") + 1
        sections.insert(at, ("Typical values used", [typical_text(rig)]))
    rig_id = read_params(rig.path).rig_id
    return Document(f"heli-id sampling — {f'rig {rig_id} ({rig.path})' if rig_id else rig.path}",
                    sections, sampling_figures(rig, analysis.channels, rec.get("Ts_s"),
                                               analysis.summary["sampling"]),
                    [Table("sampling period per channel", ["channel", "Bode Ts [s]",
                                                           "step Ts min [s]", "step Ts max [s]",
                                                           "note"], rows)])


def sampling_figures(rig: RigModel, channels, ts: float | None = None,
                     rules: dict | None = None) -> list[Figure]:
    """Bode magnitude and step response of every channel; with ``ts`` the Nyquist frequency
    π/ts on the Bode plots and, on the step responses, the rise time of the step rule
    (``rules``: :func:`heli_id.models.linear.sampling_rules` per channel) in samples at ts."""
    from scipy import signal

    from heli_id.models import linear as lin

    figs = []
    for (i, j), tf in channels.items():
        if tf.get("zero"):
            continue
        key = f"{ce150.OUTPUTS[i]}/{ce150.INPUTS[j]}"
        g, k = lin.rate_form(tf)
        mag = np.abs(lin.freqresp(g))
        lab = key if not k else f"s·{key}"
        bode = [Series(lin.W, mag, lab),
                Series(lin.W, np.full(lin.W.size, 0.03 * mag.max()), "3 % of peak", "dashed")]
        if ts:
            bode.append(Series([np.pi / ts] * 2, [mag.min(), mag.max()],
                               f"π/Ts, Ts = {ts:g} s", "dashed"))
        figs.append(Figure(f"bode_{ce150.OUTPUTS[i]}_{ce150.INPUTS[j]}", "ω [rad/s]",
                           f"|{lab}| [MU/MU{'·1/s' if k else ''}]", bode,
                           caption=f"Bode magnitude of {lab}", xscale="log", yscale="log"))
        poles = np.asarray(g["poles"])
        slow = min((abs(p.real) for p in poles if abs(p.real) > 1e-9), default=1.0)
        T = np.linspace(0, 8.0 / slow, 4000)
        _, y = signal.step((g["num"], g["den"]), T=T)
        step = [Series(T, y, lab)]
        final = y[-1]
        if abs(final) > 1e-12 * (1 + np.abs(y).max()):
            t10 = T[np.argmax(y / final >= 0.1)]
            tr = (rules or {}).get(key, {}).get("rise_time_s") or \
                T[np.argmax(y / final >= 0.9)] - t10
            t90 = t10 + tr
            lo, hi = float(np.min(y)), float(np.max(y))
            text = f"rise 10–90 %: {tr:.3g} s" + (
                f" = {tr / ts:.0f} samples at Ts = {ts:g} s" if ts else "")
            step.append(Series([t10, t10, np.nan, t90, t90], [lo, hi, np.nan, lo, hi], text,
                               "dashed"))
        figs.append(Figure(f"step_{ce150.OUTPUTS[i]}_{ce150.INPUTS[j]}", "t [s]",
                           f"step response of {lab} [MU]", step,
                           caption=f"step response of {lab}"))
    return figs
