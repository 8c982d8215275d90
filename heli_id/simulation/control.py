"""Closed loops: the manual's discrete PID (eq. 48-52) around an identified model (manual 3.11.2:
"use an arbitrarily tuned PID controller which gives the steady closed loop behaviour and
compare the responses of the simulated and real system"; 5.1.3: two loops at once).

A controller file (TOML) holds one ``[[loop]]`` per loop: the actuator it drives (``input``, a
column of the log), the signal it feeds back as logged (``output``), the column holding its
reference, and the PID: ``K``, ``Ti`` [s] (omitted: no integral action), ``Td`` [s] (omitted
or 0: none), ``N`` (derivative filter), ``Ts`` [s], ``u_min``, ``u_max``, ``offset`` (the
operating-point input added to the PID output), and optionally ``anti_windup = "clamp"``. At each
sample k, with the signs of the manual's equations put right:

    e_k = w_k − y_k,    P_k = K·e_k,    I_k = I_(k−1) + K·Ts/Ti·e_k,
    D_k = Td/(Td + N·Ts)·D_(k−1) − K·Td·N/(Td + N·Ts)·(y_k − y_(k−1))      (D_0 = 0, on y)
    u_k = clip(offset + P_k + I_k + D_k, u_min, u_max),  held until the next sample;

without anti-windup the integral runs on in saturation; with ``clamp`` it stops integrating
while the output is saturated and the error would drive it further. A loop starts settled at
the log's first sample: y_(−1) = y_0, and the integral is set so that u_0 is the logged input
(or the offset when the log has no such column).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Mapping, NamedTuple, Protocol, Sequence

import numpy as np

from heli_id.errors import InputError


@dataclass(frozen=True)
class Loop:
    name: str
    input: str
    output: str
    reference: str
    K: float
    Ts: float
    Ti: float | None = None
    Td: float | None = None
    N: float = 10.0
    u_min: float = -math.inf
    u_max: float = math.inf
    offset: float = 0.0
    anti_windup: str | None = None


def _number(where: str, d: Mapping, key: str, default=None, positive: bool = False,
            zero: str = ""):
    """A finite number of the loop's table (``positive``: > 0; with ``zero``, what 0 means,
    0 is taken too)."""
    v = d.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: '{key}' = {v!r} is not a number")
    if positive and not (v >= 0 if zero else v > 0):
        raise InputError(f"{where}: '{key}' = {v!r} must be "
                         + (f"0 ({zero}) or positive" if zero else "positive"))
    return float(v)


def parse_loop(path: str, i: int, d) -> Loop:
    where = f"{path}: loop {i + 1}"
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: each [[loop]] is a table")
    if d.get("type", "pid") != "pid":
        raise InputError(f"{where}: type {d.get('type')!r}: only 'pid' controllers")
    for key in ("input", "output", "reference"):
        if not isinstance(d.get(key), str) or not d[key]:
            raise InputError(f"{where}: needs '{key}' (a column of the log)")
    if "K" not in d or "Ts" not in d:
        raise InputError(f"{where}: needs the gain 'K' and the sample time 'Ts'")
    aw = d.get("anti_windup")
    if aw not in (None, "clamp", "none"):
        raise InputError(f"{where}: anti_windup = {aw!r}: 'clamp' or 'none'")
    lo = _number(where, d, "u_min", -math.inf)
    hi = _number(where, d, "u_max", math.inf)
    if not lo < hi:
        raise InputError(f"{where}: u_min {lo:g} must be below u_max {hi:g}")
    return Loop(str(d.get("name", f"loop {i + 1}")), d["input"], d["output"], d["reference"],
                _number(where, d, "K"), _number(where, d, "Ts", positive=True),
                _number(where, d, "Ti", positive=True),
                _number(where, d, "Td", positive=True, zero="no derivative action, as omitted"),
                _number(where, d, "N", 10.0, positive=True), lo, hi,
                _number(where, d, "offset", 0.0), None if aw == "none" else aw)


LOOP_KEYS = ("name", "input", "output", "reference", "type", "K", "Ti", "Td", "N", "Ts", "u_min",
             "u_max", "offset", "anti_windup")


def load_controller(path: str | os.PathLike) -> list[Loop]:
    """The loops of a controller file, each checked (one line naming the file and the loop)."""
    from heli_id.io.params import load_toml

    path = os.fspath(path)
    doc = load_toml(path, "controller file")
    loops = doc.get("loop")
    if not isinstance(loops, list) or not loops:
        raise InputError(f"{path}: no [[loop]] tables (a controller file holds one per loop)")
    for where, table, known in [(path, doc, ("loop",))] + [
            (f"{path}: loop {i + 1}", d, LOOP_KEYS) for i, d in enumerate(loops)
            if isinstance(d, Mapping)]:
        bad = [k for k in table if k not in known]        # a misspelt key is never ignored
        if bad:
            raise InputError(f"{where}: unknown key {bad[0]!r} (known keys: {', '.join(known)})")
    out = [parse_loop(path, i, d) for i, d in enumerate(loops)]
    seen = {}
    for lp in out:
        if lp.input in seen:
            raise InputError(f"{path}: loops '{seen[lp.input]}' and '{lp.name}' both drive "
                             f"'{lp.input}'")
        seen[lp.input] = lp.name
    if len({lp.Ts for lp in out}) > 1:
        raise InputError(f"{path}: the loops run at different sample times; give one Ts")
    return out


class PidState(NamedTuple):
    I: float
    D: float
    y_prev: float


def pid_step(lp: Loop, s: PidState, w: float, y: float) -> tuple[float, PidState]:
    """One sample of the discrete PID (module docstring): (u_k, the state after it)."""
    e = w - y
    P = lp.K * e
    inc = lp.K * lp.Ts / lp.Ti * e if lp.Ti else 0.0
    I = s.I + inc
    if lp.Td:
        a = lp.Td / (lp.Td + lp.N * lp.Ts)
        D = a * s.D - lp.K * lp.Td * lp.N / (lp.Td + lp.N * lp.Ts) * (y - s.y_prev)
    else:
        D = 0.0
    raw = lp.offset + P + I + D
    u = min(max(raw, lp.u_min), lp.u_max)
    if lp.anti_windup == "clamp" and u != raw and np.sign(inc) == np.sign(raw - u):
        I = s.I                              # saturated, and integrating would push further
    return u, PidState(I, D, y)


def pid_start(lp: Loop, w0: float, y0: float, u0: float | None) -> PidState:
    """The state before sample 0 that makes u_0 the logged input (settled start)."""
    target = lp.offset if u0 is None else u0
    e = w0 - y0
    inc = lp.K * lp.Ts / lp.Ti * e if lp.Ti else 0.0
    I0 = target - lp.offset - lp.K * e if lp.Ti else 0.0
    return PidState(I0 - inc, 0.0, y0)


class Plant(Protocol):
    """What a closed loop needs of a model: its input and output names, its state at the
    log's first sample, one sample's step, and its outputs."""

    inputs: Sequence[str]
    outputs: Sequence[str]

    def start(self, u0: np.ndarray, y0: Mapping[str, float]) -> np.ndarray: ...
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...
    def output(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...


def check_loops(loops: Sequence[Loop], plant: Plant, columns: Sequence[str], dt: float,
                label: str, require_outputs: bool = True, model: str = "the model") -> None:
    """Each loop's input and output the plant's (``model``: how a refusal names the plant,
    "the model of tf.toml"), its columns in the log, its Ts the log's."""
    for lp in loops:
        if lp.input not in plant.inputs:
            raise InputError(f"loop '{lp.name}': {model} has no input '{lp.input}' (inputs: "
                             f"{', '.join(plant.inputs)})")
        if lp.output not in plant.outputs:
            raise InputError(f"loop '{lp.name}': {model} has no output '{lp.output}' "
                             f"(outputs: {', '.join(plant.outputs)})")
        wanted = [lp.reference] + ([lp.output] if require_outputs else [])
        for col in wanted:
            if col not in columns:
                raise InputError(f"{label}: loop '{lp.name}' names column '{col}', which the "
                                 f"log lacks (columns: {', '.join(columns)})")
        if abs(lp.Ts - dt) > 1e-6 * dt:
            raise InputError(f"{label}: loop '{lp.name}' runs at Ts = {lp.Ts:g} s but the log "
                             f"is sampled every {dt:g} s: give --resample to put the log on "
                             "the controller's grid")


def closed_loop(plant: Plant, loops: Sequence[Loop], t: np.ndarray,
                signals: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Simulate the loops around the plant on the log's references; inputs no loop drives
    follow the log (or stay 0). Returns the simulated outputs and inputs by name."""
    n = t.size
    idx = {name: i for i, name in enumerate(plant.inputs)}
    oidx = {name: i for i, name in enumerate(plant.outputs)}
    U = np.zeros((n, len(plant.inputs)))
    for name, i in idx.items():
        if name in signals:
            U[:, i] = signals[name]
    y0 = {name: float(signals[name][0]) for name in plant.outputs if name in signals}
    x = plant.start(U[0].copy(), y0)
    states = {}
    Y = np.zeros((n, len(plant.outputs)))
    for k in range(n):
        y = plant.output(x, U[k - 1] if k else U[0])
        Y[k] = y
        u = U[k].copy()
        for lp in loops:
            yk, wk = float(y[oidx[lp.output]]), float(signals[lp.reference][k])
            if k == 0:
                states[lp.name] = pid_start(lp, wk, yk, float(U[0, idx[lp.input]])
                                            if lp.input in signals else None)
            u[idx[lp.input]], states[lp.name] = pid_step(lp, states[lp.name], wk, yk)
        U[k] = u
        if k < n - 1:
            x = plant.step(x, u)
    return {**{name: Y[:, i] for name, i in oidx.items()},
            **{name: U[:, i] for name, i in idx.items()}}
