"""Linear analysis of a linearised model: transfer functions, poles and zeros, Bode and step
responses, the manual's two sampling-period rules (chapter 4), and the coupling sizes.

Transfer functions come from the state-space model (``scipy.signal.ss2tf``) with pole-zero
cancellation (a minimal realisation per channel). Integrating channels (a pole at s = 0, as
the azimuth in the standard position) have no finite static gain and no bounded step
response: the sampling rules are then applied to the rate s·G(s), and that is said.

Rule 1 (Bode): the frequency above which |G(jω)| stays below 3 % of its peak is taken as the
Nyquist frequency ω_N; sampling at ω_s = 2·ω_N gives Ts = π/ω_N.
Rule 2 (step): with the 10-90 % rise time Tr, choose Ts so that Nr = Tr/Ts ∈ [4, 10].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

W = np.logspace(-3, 4, 3000)  # rad/s


def minreal_zpk(z, p, k, tol: float = 1e-6):
    z, p = list(np.atleast_1d(z)), list(np.atleast_1d(p))
    zz = []
    for zi in z:
        j = next((j for j, pj in enumerate(p) if abs(pj - zi) < tol * (1 + abs(pj))), None)
        if j is None:
            zz.append(zi)
        else:
            p.pop(j)
    return np.array(zz), np.array(p), k


def channel_tf(A, B, C, D, i: int, j: int) -> dict[str, Any]:
    from scipy import signal

    if A.shape[0] == 0:
        return {"num": [float(D[i, j])], "den": [1.0], "zeros": [], "poles": [], "gain": float(D[i, j])}
    num, den = signal.ss2tf(A, B, C, D, input=j)
    n = np.trim_zeros(np.where(np.abs(num[i]) < 1e-14 * max(1, np.abs(num[i]).max()), 0,
                               num[i]), "f")
    if n.size == 0 or np.allclose(n, 0):
        return {"num": [0.0], "den": [1.0], "zeros": [], "poles": [], "gain": 0.0, "zero": True}
    z, p, k = signal.tf2zpk(n, den)
    z, p, k = minreal_zpk(z, p, k)
    bn, ad = signal.zpk2tf(z, p, k)
    return {"num": np.real(np.atleast_1d(bn)).tolist(), "den": np.real(ad).tolist(),
            "zeros": z, "poles": p, "gain": float(np.real(k))}


def static_gain(tf) -> float:
    num, den = np.asarray(tf["num"]), np.asarray(tf["den"])
    if abs(den[-1]) < 1e-12 * np.abs(den).max():
        return float("inf")
    return float(num[-1] / den[-1])


def freqresp(tf, w=W) -> np.ndarray:
    s = 1j * w
    return np.polyval(tf["num"], s) / np.polyval(tf["den"], s)


def _integrators(tf) -> int:
    return int(sum(1 for p in tf["poles"] if abs(p) < 1e-9))


def rate_form(tf):
    """s^k·G(s): integrators removed."""
    k = _integrators(tf)
    if k == 0:
        return tf, 0
    poles = [p for p in tf["poles"] if abs(p) >= 1e-9]
    from scipy import signal

    bn, ad = signal.zpk2tf(tf["zeros"], poles, tf["gain"])
    return {"num": np.real(np.atleast_1d(bn)).tolist(), "den": np.real(ad).tolist(),
            "zeros": tf["zeros"], "poles": np.array(poles), "gain": tf["gain"]}, k


def sampling_rules(tf) -> dict[str, Any]:
    from scipy import signal

    if tf.get("zero"):
        return {"note": "no path from this input to this output"}
    g, k = rate_form(tf)
    note = f"integrating channel: rules applied to s^{k}·G(s) (the rate)" if k else ""
    mag = np.abs(freqresp(g))
    peak = mag.max()
    above = np.flatnonzero(mag >= 0.03 * peak)
    out: dict[str, Any] = {}
    if above.size and above[-1] < W.size - 1:
        wn = float(W[above[-1]])
        out["bode_nyquist_rad_s"] = wn
        out["bode_Ts_s"] = float(np.pi / wn)
    else:
        out["bode_note"] = "magnitude does not fall to 3 % of its peak within 1e4 rad/s"
    poles = np.asarray(g["poles"])
    slow = min((abs(p.real) for p in poles if abs(p.real) > 1e-9), default=1.0)
    T = np.linspace(0, 12.0 / slow, 20000)
    try:
        _, y = signal.step((g["num"], g["den"]), T=T)
    except ValueError:
        y = np.zeros_like(T)
    final = y[-1]
    if abs(final) > 1e-12 * (1 + np.abs(y).max()):
        yn = y / final
        i10 = np.argmax(yn >= 0.1)
        i90 = np.argmax(yn >= 0.9)
        tr = float(T[i90] - T[i10])
        if tr > 0:
            out["rise_time_s"] = tr
            out["step_Ts_range_s"] = [tr / 10, tr / 4]
    else:
        out["step_note"] = "the step response returns to zero: no rise time"
    if note:
        out["note"] = note
    return out


NICE = (1.0, 2.0, 2.5, 5.0)


def recommended_ts(rules: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """One sampling period for the whole rig: every channel's bound holds (the Bode rule's Ts
    and the step rule's upper end, rise time / 4), rounded down to a round value (1, 2, 2.5
    or 5 × 10^k s). Says which channel and rule bound it; {} when no channel gives a bound."""
    bounds = []
    for key, r in rules.items():
        if "bode_Ts_s" in r:
            bounds.append((r["bode_Ts_s"], key, "Bode magnitude at 3 % of its peak"))
        if "step_Ts_range_s" in r:
            bounds.append((r["step_Ts_range_s"][1], key, "rise time over at least 4 samples"))
    if not bounds:
        return {}
    bound, key, rule = min(bounds)
    k = math.floor(math.log10(bound))
    ts = max(n * 10.0 ** k for n in NICE + (10.0,) if n * 10.0 ** k <= bound * (1 + 1e-9))
    return {"Ts_s": float(f"{ts:.6g}"), "bound_s": bound, "channel": key, "rule": rule}


def poles_list(P) -> list[list[float]]:
    return [[float(np.real(p)), float(np.imag(p))] for p in np.atleast_1d(P)]


def coupling_sizes(tfs, outputs, inputs) -> dict[str, Any]:
    """Relative size of the off-diagonal channels: the peak of |G_ij(jω)| / |G_ii(jω)| over
    the direct channel's useful band (where |G_ii| is at least 3 % of its peak), for each
    output row (manual 3.10.2: a coupling may be dropped when it is small there)."""
    out = {}
    for i, yname in enumerate(outputs):
        for j, uname in enumerate(inputs):
            if i == j:
                continue
            diag = tfs[(i, i)]
            off = tfs[(i, j)]
            if off.get("zero"):
                out[f"{yname}<-{uname}"] = 0.0
                continue
            md = np.abs(freqresp(rate_form(diag)[0]))
            band = md >= 0.03 * md.max()
            ratio = np.abs(freqresp(off)) / np.maximum(np.abs(freqresp(diag)), 1e-300)
            out[f"{yname}<-{uname}"] = float(np.max(ratio[band]))
    return out
