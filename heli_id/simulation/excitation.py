"""Input signals for identification experiments, written from their definitions.

PRBS: a maximum-length sequence from a Fibonacci linear-feedback shift register of n bits
(period 2ⁿ − 1 clock periods; primitive feedback taps from the standard tables), held for
``clock`` seconds per bit, mapped to offset ± amplitude. Its spectrum is flat up to about
0.44/clock Hz.

Multisine: Σ_k A·cos(2π·f_k·t + φ_k) over the harmonics f_k = k/T of the period T inside the
band, with Schroeder phases φ_k = −π·k(k − 1)/K (low crest factor), scaled to the amplitude.
"""

from __future__ import annotations

import math
import re

import numpy as np

from heli_id.errors import InputError

# primitive polynomial taps (bit positions, 1-based) for maximum-length LFSRs
TAPS = {2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
        9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8),
        14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11),
        19: (19, 18, 17, 14), 20: (20, 17)}


def mls(bits: int, seed: int = 1) -> np.ndarray:
    """One period (2ⁿ − 1) of a maximum-length sequence of 0/1."""
    if bits not in TAPS:
        raise InputError(f"prbs: register length {bits} not in 2..20")
    state = (seed % ((1 << bits) - 1)) + 1          # any non-zero state
    out = np.empty((1 << bits) - 1, np.int8)
    taps = TAPS[bits]
    for i in range(out.size):
        out[i] = state & 1
        fb = 0
        for t in taps:
            fb ^= (state >> (bits - t)) & 1
        state = (state >> 1) | (fb << (bits - 1))
    return out


MAX_SAMPLES = 10_000_000      # a signal file of a few hundred MB: past it, a typo (--dt 1e-9)
MAX_LEVEL = 1e6               # |amplitude|, |offset| in the signal's unit
_COLUMN = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*( \[[^\[\],\n\r#]+\])?")


def check_signal(command: str, *, duration: float, dt: float, amplitude: float, offset: float,
                 column: str, **others: float | None) -> None:
    """The options of every signal, before any work, one line for the first that is wrong:
    finite numbers, a positive sample time and duration of at most MAX_SAMPLES samples, an
    amplitude and offset within ±MAX_LEVEL, positive ``others`` (clock, band, period), and a
    column name a CSV header holds (not t, no comma or line break; a unit in brackets)."""
    named = {"duration": duration, "dt": dt, "amplitude": amplitude, "offset": offset, **others}
    for key, v in named.items():
        if v is not None and not math.isfinite(v):
            raise InputError(f"{command}: --{key.replace('_', '-')} {v}: not a finite number")
    for key in ["duration", "dt", "amplitude"] + list(others):
        v = named[key]
        if v is not None and not v > 0:
            raise InputError(f"{command}: --{key.replace('_', '-')} {v:g}: must be positive")
    if duration / dt > MAX_SAMPLES:
        raise InputError(f"{command}: --duration {duration:g} s at --dt {dt:g} s is "
                         f"{duration / dt:.3g} samples, more than {MAX_SAMPLES:.0e}")
    for key in ("amplitude", "offset"):
        if abs(named[key]) > MAX_LEVEL:
            raise InputError(f"{command}: --{key} {named[key]:g}: beyond ±{MAX_LEVEL:g}")
    if column.split(" [")[0] == "t" or not _COLUMN.fullmatch(column):
        raise InputError(f"{command}: --column {column!r}: not a signal's name (letters, "
                         "digits, '_' and '.', a unit as 'u1 [V]'; t is the time)")


def whole_samples(command: str, key: str, value: float, dt: float) -> int:
    """A time ``value`` [s] (``--key``) as its whole number of samples of ``dt`` (to 1e-6),
    or one line: a PRBS bit or a multisine period of a fraction of a sample is not the
    signal its header states."""
    n = value / dt
    if value <= 0 or abs(n - round(n)) > 1e-6 * n:
        raise InputError(f"{command}: --{key} {value:g} s is not a whole number of samples "
                         f"of {dt:g} s")
    return int(round(n))


def prbs(duration: float, dt: float, clock: float, amplitude: float, offset: float = 0.0,
         bits: int | None = None, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t, u): a PRBS of ``duration`` s sampled at ``dt``, one bit per ``clock`` s."""
    if not (dt > 0 and clock >= dt and duration > clock):
        raise InputError("prbs: need 0 < dt <= clock < duration")
    per_bit = whole_samples("prbs", "clock", clock, dt)
    n = int(round(duration / dt))
    nbits_needed = int(np.ceil(n / per_bit))
    if bits is None:
        bits = int(min(20, max(2, np.ceil(np.log2(nbits_needed + 1)))))
    seq = mls(bits, seed)
    seq = np.resize(seq, nbits_needed)
    u = offset + amplitude * (2.0 * np.repeat(seq, per_bit)[:n] - 1.0)
    return np.arange(n) * dt, u


def multisine(duration: float, dt: float, f_min: float, f_max: float, amplitude: float,
              offset: float = 0.0, period: float | None = None,
              odd: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(t, u): a Schroeder-phased multisine with harmonics of ``period`` in [f_min, f_max] Hz,
    peak amplitude ``amplitude``. ``odd``: only the odd harmonics, so that even-order
    distortions of a nonlinear rig fall on the unexcited lines (Pintelon & Schoukens §3.4)
    and leave the frequency response at the excited ones. The period must be a whole number
    of samples (the signal then repeats exactly: ``fit frf`` averages over its periods)."""
    period = duration if period is None else period
    if not (0 < f_min < f_max < 0.5 / dt):
        raise InputError(f"multisine: need 0 < f_min < f_max < Nyquist ({0.5 / dt:g} Hz)")
    whole_samples("multisine", "period", period, dt)
    t = np.arange(int(round(duration / dt))) * dt
    k = np.arange(int(np.ceil(f_min * period)), int(np.floor(f_max * period)) + 1)
    if odd:
        k = k[k % 2 == 1]
    if k.size == 0:
        raise InputError("multisine: no harmonic of the period lies in the band")
    K = k.size
    phases = -np.pi * np.arange(1, K + 1) * np.arange(K) / K
    x = np.empty(t.size)
    rows = max(1, 2_000_000 // K)              # in blocks: memory of one block, any length
    for a in range(0, t.size, rows):
        x[a:a + rows] = np.cos(2 * np.pi * np.outer(t[a:a + rows], k / period)
                               + phases).sum(axis=1)
    x *= amplitude / np.max(np.abs(x))
    return t, offset + x


def spectrum(u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density (Welch) of the signal about its mean."""
    from scipy.signal import welch

    f, p = welch(u - np.mean(u), fs=1.0 / dt, nperseg=min(4096, u.size))
    return f, p


def signal_document(t: np.ndarray, u: np.ndarray, column: str, kind: str,
                    meta: dict, command: str):
    """The report of a designed signal: its settings, the signal and its spectrum."""
    from heli_id.report.document import Document
    from heli_id.report.figures import Figure, Series

    f, p = spectrum(u, float(t[1] - t[0]))
    figs = [Figure("signal", "t [s]", f"{column} [MU]", [Series(t, u, column, "step")],
                   caption=f"{kind} signal"),
            Figure("spectrum", "f [Hz]", "PSD [MU²/Hz]", [Series(f[1:], p[1:], "Welch PSD")],
                   caption="power spectral density", xscale="log", yscale="log")]
    settings = [f"{k} = {v}" for k, v in meta.items()] + [
        f"{t.size} samples, dt = {t[1] - t[0]:g} s, range {u.min():.4g} … {u.max():.4g}"]
    return Document(f"heli-id excite {kind}: {column}",
                    [("Signal", settings), ("Reproduce with", [command])], figs)
