"""Frequency-response estimates with their uncertainty (``fit frf``, and the data's FRF under
every Bode plot of a fitted model).

**Periodic** (a multisine of ``excite multisine``, period P samples): the record is cut into
whole periods, the first dropped (its transient), the DFTs of the others U_p(k), Y_p(k)
averaged at the excited harmonics: Ĝ = Ȳ/Ū. The noise comes from the spread of the periods
(Pintelon & Schoukens, *System Identification: a Frequency Domain Approach*, 2nd ed., §2.5):

    σ²_Ŷ = Σ|Y_p − Ȳ|²/((P−1)P),  likewise σ²_Û, σ²_ŶÛ;
    var Ĝ ≈ |Ĝ|²·(σ²_Ŷ/|Ȳ|² + σ²_Û/|Ū|² − 2 Re(σ²_ŶÛ/(Ȳ Ū*)))

**spa** (Blackman–Tukey, MATLAB ``spa``): covariances for |τ| ≤ M lags under a Hann lag
window, Φ_u, Φ_yu, Φ_y at each frequency, Ĝ = Φ_yu Φ_u⁻¹ (several inputs: the matrix
inverse), the noise spectrum Φ_v = Φ_y − Φ_yu Φ_u⁻¹ Φ_uy of the spectra smoothed by a
non-negative Hann kernel of ± one resolution (the lag-windowed spectra, whose spectral window
has negative side lobes, can give Φ_v < 0: no estimate there, not zero noise), and (Ljung,
*System Identification*, 2nd ed., §6.4)

    var Ĝ_ij ≈ (Σ w_τ²/N)·Φ_v,ii·(Φ_u⁻¹)_jj,      resolution ≈ 1/(M·Ts) Hz

**etfe** (Welch): Hann-windowed segments of L samples, half overlapping, averaged cross and
auto spectra; var Ĝ ≈ |Ĝ|²(1 − γ²)/(γ² n_eff) with γ² the coherence (Bendat & Piersol §9.2),
n_eff the number of independent averages; resolution ≈ 1.5/(L·Ts) Hz (Hann).

A windowed estimate is biased where |G| curves faster than the window's width: at a resonance
sharper than the resolution the peak is flattened and widened; :func:`leakage_warnings` says
where. "stderr" is the standard deviation of the complex estimate, √E|Ĝ − G|² (each of the
real and imaginary parts has about stderr/√2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(kw_only=True)
class FRF:
    freq_hz: np.ndarray
    G: np.ndarray                 # complex, shape (F,) SISO or (F, l, m)
    stderr: np.ndarray            # same shape, real
    coherence: np.ndarray         # same shape, in [0, 1]
    method: str
    resolution_hz: float
    diagnostics: dict = field(default_factory=dict)


def _periods(u: np.ndarray, y: np.ndarray, P: int, drop_first: bool):
    n = u.size // P
    if n < 2 + int(drop_first):
        raise ValueError(f"the record holds {n} whole period(s) of {P} samples: periodic "
                         f"averaging needs at least {2 + int(drop_first)}")
    k0 = 1 if drop_first else 0
    Up = np.fft.rfft(u[k0 * P:n * P].reshape(n - k0, P), axis=1)
    Yp = np.fft.rfft(y[k0 * P:n * P].reshape(n - k0, P), axis=1)
    return Up, Yp


def periodic(u: np.ndarray, y: np.ndarray, Ts: float, period: int,
             drop_first: bool = True) -> FRF:
    """Averaged over whole periods at the excited harmonics (input above −40 dB of its
    strongest harmonic)."""
    Up, Yp = _periods(np.asarray(u, float), np.asarray(y, float), period, drop_first)
    P = Up.shape[0]
    Um, Ym = Up.mean(axis=0), Yp.mean(axis=0)
    power = np.abs(Um)
    exc = np.flatnonzero(power > 1e-2 * power[1:].max())
    exc = exc[exc > 0]
    dU, dY = Up[:, exc] - Um[exc], Yp[:, exc] - Ym[exc]
    sU = (np.abs(dU) ** 2).sum(0) / ((P - 1) * P)
    sY = (np.abs(dY) ** 2).sum(0) / ((P - 1) * P)
    sYU = (dY * dU.conj()).sum(0) / ((P - 1) * P)
    G = Ym[exc] / Um[exc]
    rel = (sY / np.abs(Ym[exc]) ** 2 + sU / np.abs(Um[exc]) ** 2
           - 2 * np.real(sYU / (Ym[exc] * Um[exc].conj())))
    var = np.abs(G) ** 2 * np.clip(rel, 0, None)
    coh = (np.abs((Yp[:, exc] * Up[:, exc].conj()).sum(0)) ** 2
           / ((np.abs(Up[:, exc]) ** 2).sum(0) * (np.abs(Yp[:, exc]) ** 2).sum(0)))
    f = exc / (period * Ts)
    return FRF(freq_hz=f, G=G, stderr=np.sqrt(var), coherence=np.clip(coh, 0, 1),
               method="periodic", resolution_hz=1 / (period * Ts),
               diagnostics={"periods_used": int(P), "period_samples": int(period),
                            "first_period_dropped": bool(drop_first),
                            "excited_harmonics": int(exc.size),
                            "noise": "variance from the spread of the periods"})


def _covariances(a: np.ndarray, b: np.ndarray, M: int) -> np.ndarray:
    """R_ab(τ) = (1/N) Σ a(k+τ) b(k) for τ = −M..M (columns of a, b: signals)."""
    N = a.shape[0]
    nfft = 1 << int(np.ceil(np.log2(2 * N)))
    Fa, Fb = np.fft.rfft(a, nfft, axis=0), np.fft.rfft(b, nfft, axis=0)
    R = np.fft.irfft(Fa[:, :, None] * Fb[:, None, :].conj(), nfft, axis=0) / N
    return np.concatenate([R[nfft - M:], R[:M + 1]])          # lags −M..M


def spa(u: np.ndarray, y: np.ndarray, Ts: float, lags: int | None = None,
        freq_hz: np.ndarray | None = None) -> FRF:
    """Blackman–Tukey estimate (u: N×m, y: N×l; 1-D for one signal)."""
    u2 = np.asarray(u, float).reshape(len(u), -1)
    y2 = np.asarray(y, float).reshape(len(y), -1)
    u2, y2 = u2 - u2.mean(0), y2 - y2.mean(0)
    N, m = u2.shape
    l = y2.shape[1]
    M = int(lags or max(10, min(N // 10, 4000)))
    M = min(M, N - 1)
    tau = np.arange(-M, M + 1)
    w = 0.5 * (1 + np.cos(np.pi * tau / (M + 1)))                  # Hann lag window
    if freq_hz is None:                 # 400 log-spaced from a quarter resolution to Nyquist
        freq_hz = np.logspace(np.log10(0.25 / (M * Ts)), np.log10(0.5 / Ts), 400)
    E = np.exp(-2j * np.pi * np.outer(freq_hz * Ts, tau)) * w        # F × lags
    z = np.hstack([y2, u2])
    R = _covariances(z, z, M)                                       # lags × (l+m) × (l+m)
    Phi = np.einsum("ft,tij->fij", E, R) * Ts
    Pyu, Puu = Phi[:, :l, l:], Phi[:, l:, l:]
    Pui = np.linalg.pinv(Puu, hermitian=True)     # a constant input: no information, no crash
    G = Pyu @ Pui
    pv, py = _noise_spectrum(z, l, Ts, np.asarray(freq_hz, float), 1 / (M * Ts), M)
    pui = np.real(np.diagonal(Pui, axis1=1, axis2=2))               # F × m
    c = (w ** 2).sum() / N
    var = c * pv[:, :, None] * pui[:, None, :]
    coh = 1 - pv / np.where(py > 0, py, np.inf)
    coh = np.repeat(np.clip(coh, 0, 1)[:, :, None], m, axis=2)
    out = FRF(freq_hz=np.asarray(freq_hz, float), G=G, stderr=np.sqrt(np.clip(var, 0, None)),
              coherence=coh, method="spa", resolution_hz=1 / (M * Ts),
              diagnostics={"lags": M, "window": "Hann lag window",
                           "variance_factor": float(c), "noise": NOISE})
    return _squeeze(out, m, l)


NOISE = ("Phi_y - Phi_yu Phi_u^-1 Phi_uy of the periodograms smoothed by a Hann kernel of "
         "+/- one resolution (non-negative; the Hann lag window's spectra can give < 0)")


def _noise_spectrum(z, l, Ts, freq_hz, width, M):
    """Φ_v and Φ_y (F × l) of z = [y u] (N × (l+m), means removed): the periodogram matrices
    (Ts/N) Z(f_k) Z(f_k)ᴴ on a DFT grid of L ≥ max(N, 4M) points averaged under a Hann kernel
    of half-width ``width`` (the main lobe of the Hann lag window), then Φ_v = Φ_y −
    Φ_yu Φ_u⁻¹ Φ_uy. A non-negative kernel keeps the smoothed spectral matrix positive
    semi-definite, so Φ_v ≥ 0 (Cauchy–Schwarz), zero only where every periodogram under the
    kernel is of one direction. The Hann lag window's own spectral window has negative side
    lobes: under a step's strong low-frequency power its Φ_y − Φ_yu Φ_u⁻¹ Φ_uy went below
    zero, and a clipped Φ_v = 0 claimed exact knowledge (zero stderr, coherence 1)."""
    N = z.shape[0]
    L = 1 << int(np.ceil(np.log2(max(N, 4 * M))))
    Z = np.fft.rfft(z, L, axis=0)
    fk = np.arange(Z.shape[0]) / (L * Ts)
    pv, py = np.empty((freq_hz.size, l)), np.empty((freq_hz.size, l))
    for i, f in enumerate(freq_hz):
        a, b = np.searchsorted(fk, [f - width, f + width])
        k = 0.5 * (1 + np.cos(np.pi * (fk[a:b] - f) / width))
        S = (Z[a:b].T * k) @ Z[a:b].conj() * (Ts / (N * k.sum()))
        Sv = S[:l, :l] - S[:l, l:] @ np.linalg.pinv(S[l:, l:], hermitian=True) @ S[l:, :l]
        pv[i], py[i] = np.real(np.diag(Sv)), np.real(np.diag(S[:l, :l]))
    return np.clip(pv, 0, None), py


def _squeeze(f: FRF, m: int, l: int) -> FRF:
    if m == 1 and l == 1:
        f.G, f.stderr, f.coherence = f.G[:, 0, 0], f.stderr[:, 0, 0], f.coherence[:, 0, 0]
    return f


def etfe(u: np.ndarray, y: np.ndarray, Ts: float, segment: int | None = None) -> FRF:
    """Welch's averaged periodograms for one input and one output."""
    u = np.asarray(u, float) - np.mean(u)
    y = np.asarray(y, float) - np.mean(y)
    N = u.size
    L = int(segment or max(32, min(N // 8, 4096)))
    L = min(L, N)
    step = L // 2
    starts = np.arange(0, N - L + 1, step)
    win = np.hanning(L)
    Us = np.fft.rfft(u[starts[:, None] + np.arange(L)] * win, axis=1)
    Ys = np.fft.rfft(y[starts[:, None] + np.arange(L)] * win, axis=1)
    Suu, Syy = (np.abs(Us) ** 2).mean(0), (np.abs(Ys) ** 2).mean(0)
    Syu = (Ys * Us.conj()).mean(0)
    keep = np.arange(1, Suu.size)
    G = Syu[keep] / Suu[keep]
    coh = np.clip(np.abs(Syu[keep]) ** 2 / (Suu[keep] * Syy[keep]), 0, 1)
    n_eff = max(1.0, starts.size * 0.9 if starts.size > 1 else 1.0)   # Hann, 50 % overlap
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.abs(G) ** 2 * (1 - coh) / (np.maximum(coh, 1e-12) * n_eff)
    return FRF(freq_hz=keep / (L * Ts), G=G, stderr=np.sqrt(var), coherence=coh,
               method="etfe", resolution_hz=1.5 / (L * Ts),
               diagnostics={"segment_samples": L, "segments": int(starts.size),
                            "window": "Hann, 50 % overlap"})


def detect_period(u: np.ndarray, min_periods: int = 3) -> int | None:
    """The shortest P with u(k + P) = u(k) to 1e-9 of its range over the record and at least
    ``min_periods`` whole periods, or None."""
    u = np.asarray(u, float)
    span = np.ptp(u)
    if span == 0:
        return None
    for P in range(4, u.size // min_periods + 1):
        if abs(u[P] - u[0]) <= 1e-9 * span and np.max(np.abs(u[P:] - u[:-P])) <= 1e-9 * span:
            return P
    return None


def leakage_warnings(frf: FRF, z: float = 2.0) -> list[str]:
    """A windowed estimate flattens a resonance whose half-power width is not wider than
    about three resolutions. The candidate is the frequency where |Ĝ| − z·stderr is largest
    (the estimate's surest peak; leakage lowers the coherence at a sharp resonance itself, so
    a coherence gate would pick a flank of it). It is a resonance only if |Ĝ| falls below
    half power on both sides and its |Ĝ| − z·stderr stands above |Ĝ| + z·stderr at the lowest
    point of each side: a ripple of a noisy estimate (the flat floor of a step record) does
    not stand out of its own error band, and a maximum at the lowest frequency is no peak."""
    if frf.method == "periodic":
        return []
    g = np.abs(frf.G if frf.G.ndim == 1 else frf.G[:, 0, 0])
    se = frf.stderr if frf.stderr.ndim == 1 else frf.stderr[:, 0, 0]
    f = frf.freq_hz
    k = int(np.argmax(g - z * se))
    edges = _half_power(g, k)
    if edges is None:
        return []                       # no peak: a low-pass or a rising edge
    top = g + z * se
    if max(top[:k].min(), top[k + 1:].min()) >= g[k] - z * se[k]:
        return []                       # not out of its error band on each side
    k = edges[0] + 1 + int(np.argmax(g[edges[0] + 1:edges[1]]))   # the estimate's own peak
    lo, hi = _half_power(g, k) or edges
    width = f[hi] - f[lo]
    if width > 3 * frf.resolution_hz:
        return []
    return [f"the resonance at {f[k]:.3g} Hz (half-power width {width:.3g} Hz) is not wider "
            f"than three resolutions ({frf.resolution_hz:.3g} Hz each): leakage flattens its "
            "peak, a bias beyond the standard errors; use more lags (--lags), a longer record "
            "or a periodic excitation"]


def _half_power(g: np.ndarray, k: int) -> tuple[int, int] | None:
    """The nearest frequencies either side of ``k`` where |Ĝ| is below |Ĝ_k|/√2, or None."""
    lo = np.flatnonzero(g[:k] < g[k] / np.sqrt(2))
    hi = np.flatnonzero(g[k:] < g[k] / np.sqrt(2))
    return (int(lo[-1]), k + int(hi[0])) if lo.size and hi.size else None


def response(A, B, C, D, freq_hz, Ts: float | None = None) -> np.ndarray:
    """G(jω) of a continuous model (``Ts`` None) or G(e^{jωTs}) of a discrete one: F×l×m."""
    n = A.shape[0]
    w = 2 * np.pi * np.asarray(freq_hz, float)
    s = np.exp(1j * w * Ts) if Ts else 1j * w
    out = np.empty((w.size, C.shape[0], B.shape[1]), complex)
    for k, z in enumerate(s):
        out[k] = C @ np.linalg.solve(z * np.eye(n) - A, B) + D
    return out
