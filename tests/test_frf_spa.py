"""spa's noise spectrum and standard errors, and its resonance (leakage) warning, against
records with known truth: a step into a low-pass (the 2-DOF pitch log's kind of record) and
white noise into a lightly damped mode."""

from __future__ import annotations

import re

import numpy as np
from scipy.signal import cont2discrete, lfilter

from heli_id.kinds.frf import estimator as frf


def _second_order(f_n, zeta, gain, Ts):
    w = 2 * np.pi * f_n
    b, a, _ = cont2discrete(([gain * w ** 2], [1, 2 * zeta * w, w ** 2]), Ts, "zoh")
    return b.ravel(), a


def _step_record(seed, sigma=0.003, N=600, Ts=0.02):
    """A 18.7 V step after 22 samples at rest into a critically damped 0.16 Hz low-pass."""
    b, a = _second_order(0.16, 1.0, 0.05, Ts)
    u = np.where(np.arange(N) >= 22, 18.7, 0.0)
    return u, lfilter(b, a, u) + sigma * np.random.default_rng(seed).standard_normal(N)


def test_spa_on_a_step_record_claims_no_exact_frequency():
    """Under a step the lag-windowed Φ_y − |Φ_yu|²/Φ_u went negative at some frequencies and
    was clipped: stderr 0, coherence 1 there. The reported stderr must nowhere fall below half
    the estimate's actual scatter over noise realisations (the scatter alone, its bias aside)."""
    runs = [frf.spa(*_step_record(s), 0.02) for s in range(40)]
    G = np.array([r.G for r in runs])
    se = np.array([r.stderr for r in runs])
    assert np.all(se > 0) and np.all(np.array([r.coherence for r in runs]) < 1)
    scatter = np.sqrt(np.mean(np.abs(G - G.mean(0)) ** 2, axis=0))
    assert np.all(se.mean(0) >= 0.5 * scatter)


def test_spa_stderr_matches_the_scatter_on_white_noise():
    """White noise through a first-order 1 Hz low-pass with output noise: the mean reported
    stderr is the estimates' scatter to 20 % (median over frequencies), and the truth lies
    within 3 stderr at ≥ 90 % of the frequencies below the corner, within 10 % of |G|."""
    Ts, N = 0.02, 3000
    a = np.exp(-2 * np.pi * Ts)
    G, se = [], []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal(N)
        est = frf.spa(u, lfilter([1 - a], [1, -a], u) + 0.05 * rng.standard_normal(N), Ts)
        G.append(est.G)
        se.append(est.stderr)
    G, se, f = np.array(G), np.array(se), est.freq_hz
    G0 = (1 - a) / (1 - a * np.exp(-2j * np.pi * f * Ts))
    scatter = np.sqrt(np.mean(np.abs(G - G.mean(0)) ** 2, axis=0))
    assert 0.8 < np.median(scatter / se.mean(0)) < 1.2
    band = f < 1.0
    assert (np.abs(G - G0) <= 3 * se)[:, band].mean() >= 0.9
    assert np.median(np.abs(G[:, band] - G0[band]) / np.abs(G0[band])) < 0.1


def _resonance_at(warnings):
    hits = [float(m.group(1)) for w in warnings
            for m in [re.match(r"the resonance at ([0-9.]+) Hz", w)] if m]
    return hits[0] if hits else None


def test_no_resonance_warning_from_the_ripple_of_a_step_record():
    """A critically damped low-pass has no resonance: the ripple of its step-record estimate
    (flat, noisy, far above the truth at high frequencies) is not one."""
    for seed in range(10):
        est = frf.spa(*_step_record(seed), 0.02)
        assert _resonance_at(frf.leakage_warnings(est)) is None


def test_resonance_warning_fires_on_a_sharp_mode():
    """White noise into a 1 Hz mode with ζ = 0.05 (half-power width 0.1 Hz), resolution
    0.333 Hz: the warning fires, at the flattened peak (within 15 % of 1 Hz); picked among
    the coherent frequencies (leakage lowers the coherence at the peak) it was missed."""
    Ts, N = 0.01, 3000
    b, a = _second_order(1.0, 0.05, 1.0, Ts)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal(N)
        est = frf.spa(u, lfilter(b, a, u) + 0.05 * rng.standard_normal(N), Ts)
        f = _resonance_at(frf.leakage_warnings(est))
        assert f is not None and abs(f - 1.0) < 0.15


def test_a_peak_that_stands_out_on_one_side_only_is_no_resonance():
    """The peak must stand above the error band on each side: a sharp peak whose left flank
    is lost in its band is not warned of, the same peak with both flanks clear is."""
    from heli_id.kinds.frf.estimator import FRF, leakage_warnings

    f = np.linspace(0.1, 5.0, 50)
    g = 1.0 + 9.0 * np.exp(-((f - 2.0) / 0.08) ** 2)          # a sharp peak at 2 Hz
    k = int(np.argmin(np.abs(f - 2.0)))
    se = np.full(f.size, 0.01)

    def warned(stderr):
        est = FRF(freq_hz=f, G=g.astype(complex), stderr=stderr, coherence=np.ones(f.size),
                  method="spa", resolution_hz=0.1)
        return leakage_warnings(est)

    assert warned(se)                                          # both flanks clear: warned
    noisy = se.copy()
    noisy[:k] = 6.0                                            # the left flank in its band
    assert warned(noisy) == []
