"""Spectral lines that stand out of a Welch power spectral density by a statistical test.

A Welch estimate averages K windowed, overlapping periodograms; at each frequency it is
distributed as P·χ²_ν/ν with ν equivalent degrees of freedom,

    ν = 2K / (1 + 2·Σ_{j=1}^{K−1} (1 − j/K)·ρ_j),   ρ_j = (Σ_n w_n·w_{n+jD})² / (Σ_n w_n²)²

for a window w and a step D between segments (Welch 1967; Percival & Walden, Spectral
Analysis for Physical Applications, §6.17). The noise floor is the running median of the
estimate (robust to the lines themselves) divided by the median of χ²_ν/ν; a line is a local
maximum above floor·χ²_ν(1 − α/M)/ν, the level that noise alone exceeds with probability α
somewhere among the M frequencies (Bonferroni). With 30 averaged segments that level is about
2.5 dB above the floor: a line 8 dB above it is found, and noise alone raises a false line in
about one spectrum in a hundred.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from heli_id.solvers.signals.oscillation import find_maxima


def welch_dof(n: int, nperseg: int, noverlap: int | None = None,
              window: np.ndarray | None = None) -> float:
    """Equivalent degrees of freedom of a Welch estimate of n samples (Hann by default,
    half-overlapping segments as ``scipy.signal.welch``)."""
    L = min(nperseg, n)
    D = L - (L // 2 if noverlap is None else noverlap)
    # scipy's default: the periodic Hann window
    w = (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(L) / L) if window is None
         else np.asarray(window, float))
    K = max(1, (n - L) // D + 1)
    s2 = float(w @ w) ** 2
    rho = [float(w[j * D:] @ w[:L - j * D]) ** 2 / s2 if j * D < L else 0.0 for j in range(1, K)]
    return 2 * K / (1 + 2 * sum((1 - j / K) * r for j, r in enumerate(rho, start=1)))


def running_median(x: np.ndarray, half: int) -> np.ndarray:
    n = x.size
    return np.array([np.median(x[max(0, i - half):min(n, i + half + 1)]) for i in range(n)])


class Line(NamedTuple):
    frequency: float        # Hz
    psd: float
    floor: float            # noise floor there
    excess_db: float        # 10·log10(psd / floor)


def spectral_lines(f: np.ndarray, P: np.ndarray, dof: float, *, alpha: float = 0.01,
                   min_spacing_hz: float = 0.0) -> tuple[list[Line], float]:
    """Lines standing out of the Welch estimate P(f) at false-alarm probability ``alpha`` over
    the whole spectrum; returns the lines and the threshold over the floor [dB]."""
    from scipy.special import chdtri

    f, P = np.asarray(f, float), np.asarray(P, float)
    M = P.size
    floor = running_median(P, max(5, M // 40)) / (chdtri(dof, 0.5) / dof)
    factor = chdtri(dof, alpha / M) / dof
    df = f[1] - f[0] if f.size > 1 else 1.0
    idx = find_maxima(P / floor, distance=max(1, int(round(min_spacing_hz / df))))
    lines = [Line(float(f[i]), float(P[i]), float(floor[i]), float(10 * np.log10(P[i] / floor[i])))
             for i in idx if P[i] > factor * floor[i]]
    return lines, float(10 * np.log10(factor))
