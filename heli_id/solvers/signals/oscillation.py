"""Free oscillations: the dominant period, successive maxima, and the damped-sinusoid fit
(optionally about a drifting centre).

Every rig has a lightly damped pendulum somewhere (the CE150 body after a release, the Quanser
arm after a voltage step, a twin-rotor part swinging about a pivot), and every one of them is
measured the same way:

- ``dominant_period``: the strongest line of a zero-padded, Hann-windowed FFT;
- ``find_maxima``: local maxima (a plateau of equal samples, as an encoder gives, counts once,
  at its middle), thinned to a minimum spacing keeping the highest, and kept when their
  prominence (height above the higher of the lowest points between them and the next higher
  sample on either side) is large enough: the definitions of ``scipy.signal.find_peaks``,
  written in numpy so that a fit does not import ``scipy.signal`` for them;
- ``damped_sinusoid_fit``: least squares of c + A·e^(−σt)·cos(ωd·t + φ), started from the
  zero crossings and the decay of successive maxima; ωn² = σ² + ωd², ζ = σ/ωn.
"""

from __future__ import annotations

import math

import numpy as np


def dominant_period(t: np.ndarray, x: np.ndarray) -> float:
    """Period [s] of the strongest spectral line of x (zero-padded FFT, mean removed)."""
    x = np.asarray(x, float)
    n = 1 << int(np.ceil(np.log2(8 * x.size)))
    X = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), n))
    f = np.fft.rfftfreq(n, t[1] - t[0])
    k = int(np.argmax(X[1:])) + 1
    return 1.0 / f[k]


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of x; a flat top counts once, at its middle."""
    x = np.asarray(x, float)
    d = np.diff(x)
    nz = np.flatnonzero(d != 0)
    if nz.size < 2:
        return np.array([], int)
    s = np.sign(d[nz])
    k = np.flatnonzero((s[:-1] > 0) & (s[1:] < 0))
    return ((nz[k] + 1 + nz[k + 1]) // 2).astype(int)


def _thin(x: np.ndarray, peaks: np.ndarray, distance: int) -> np.ndarray:
    """Keep the highest peaks first, dropping any closer than ``distance`` to a kept one."""
    keep = np.ones(peaks.size, bool)
    for i in np.argsort(x[peaks])[::-1]:       # as scipy.signal.find_peaks orders them
        if not keep[i]:
            continue
        near = np.abs(peaks - peaks[i]) < distance
        near[i] = False
        keep &= ~near
    return peaks[keep]


def prominence(x: np.ndarray, peak: int) -> float:
    """Height of x[peak] above the higher of its two bases (the lowest points between it and
    the nearest higher sample on each side, or the ends)."""
    h = x[peak]
    left = np.flatnonzero(x[:peak] > h)
    lo = left[-1] + 1 if left.size else 0
    right = np.flatnonzero(x[peak + 1:] > h)
    hi = peak + right[0] if right.size else x.size - 1
    return float(h - max(x[lo:peak + 1].min(), x[peak:hi + 1].min()))


def find_maxima(x: np.ndarray, *, distance: int = 1, min_prominence: float = 0.0) -> np.ndarray:
    """Local maxima at least ``distance`` samples apart with at least ``min_prominence``."""
    x = np.asarray(x, float)
    peaks = local_maxima(x)
    if distance > 1 and peaks.size > 1:
        peaks = _thin(x, peaks, distance)
    if min_prominence > 0:
        peaks = np.array([p for p in peaks if prominence(x, p) >= min_prominence], int)
    return peaks


def oscillation_start(t: np.ndarray, x: np.ndarray, c0: float) -> tuple[float, float]:
    """Period and decay rate of x − c0 from its zero crossings and successive maxima
    (crossings closer than a tenth of the median spacing are noise and are merged)."""
    y = x - c0
    cr = t[np.flatnonzero(np.diff(np.sign(y)) != 0)]
    if cr.size >= 3:
        d = np.diff(cr)
        d = d[d > 0.1 * np.median(d)]
        T = 2 * float(np.median(d)) if d.size else float(t[-1] - t[0])
    else:
        T = dominant_period(t, y)
    k = max(1, int(round(T / (t[1] - t[0]))))
    peaks = [np.max(np.abs(y[i:i + k])) for i in range(0, min(y.size, 6 * k), k)]
    peaks = [p for p in peaks if p > 0]
    sig = (math.log(peaks[0] / peaks[-1]) / ((len(peaks) - 1) * T)
           if len(peaks) > 1 and peaks[-1] < peaks[0] else 0.05)
    return T, max(sig, 1e-3)


def damped_sinusoid(t0: np.ndarray, theta) -> np.ndarray:
    """c + A·e^(−σ·t0)·cos(ωd·t0 + φ) for θ = (c, A, σ, ωd, φ); with a sixth element c1 the
    centre drifts, c + c1·t0."""
    c, A, s, w, ph = theta[:5]
    drift = theta[5] * t0 if len(theta) > 5 else 0.0
    return c + drift + A * np.exp(-s * t0) * np.cos(w * t0 + ph)


def damped_sinusoid_fit(t: np.ndarray, x: np.ndarray, start=None, *, max_nfev: int | None = 400,
                        restarts: int = 2, spread: float = 1.5, drift: bool = False):
    """Least squares of c + A·e^(−σt)·cos(ωd·t + φ) (t from the record's first sample), with
    ``drift`` a centre moving as c + c1·t (a rest position that creeps: a motor warming up).
    ``start`` (c, A, σ, ωd, φ[, c1]) overrides the crossings-and-peaks start; the other
    arguments go to :func:`heli_id.solvers.nonlinear.nonlinear_lsq`. Returns the FitResult
    and the model θ ↦ x̂(t)."""
    from heli_id.solvers.nonlinear import nonlinear_lsq

    t0 = t - t[0]
    names, units = ["c", "A", "sigma", "omega_d", "phase"], ["rad", "rad", "1/s", "rad/s", "rad"]
    if start is not None and len(start) != 5 + drift:
        raise ValueError(f"damped_sinusoid_fit: start needs {5 + drift} values (drift={drift})")
    if start is None:
        if drift:
            c1, c0 = np.polyfit(t0, x, 1)
            T, sig0 = oscillation_start(t, x - c1 * t0, c0)
            start = [c0, float(x[0] - c0), sig0, 2 * math.pi / T, 0.0, c1]
        else:
            c0 = float(np.mean(x[-max(x.size // 5, 5):]))
            T, sig0 = oscillation_start(t, x, c0)
            start = [c0, float(x[0] - c0), sig0, 2 * math.pi / T, 0.0]
    if drift:
        names, units = names + ["drift"], units + ["rad/s"]

    def model(th):
        return damped_sinusoid(t0, th)
    fit = nonlinear_lsq(lambda th: x - model(th), list(start), names, units,
                        max_nfev=max_nfev, restarts=restarts, spread=spread)
    return fit, model


def natural_frequency(fit) -> tuple[float, float, float]:
    """ωn = √(σ² + ωd²), its standard error, and ζ = σ/ωn from a damped-sinusoid fit."""
    s, w = fit.values[2], fit.values[3]
    wn = math.sqrt(s * s + w * w)
    g = np.array([s / wn, w / wn])
    se = math.sqrt(max(float(g @ fit.covariance[np.ix_([2, 3], [2, 3])] @ g), 0.0))
    return wn, se, s / wn
