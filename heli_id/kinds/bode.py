"""The Bode figures of the generic model fits (tf, arx; ss has its own MIMO one): the model's
frequency response over the data's (spa, with its ± 3 stderr band and the coherence), so
that the report shows where a model holds. The model is drawn as the sampled rig sees it:
a continuous one through the zero-order hold at the data's Ts."""

from __future__ import annotations

import numpy as np

from heli_id.report.figures import Figure, bode_figures


def gain_unit(yu: str, uu: str) -> str:
    yu, uu = yu or "1", uu or "1"
    return "1" if yu == uu else (yu if uu == "1" else f"{yu}/{uu}")


def tf_state_space(num, den):
    """Controllable canonical form of num(s)/den(s) (den monic after scaling, strictly
    proper or proper)."""
    num, den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    b = np.r_[np.zeros(n + 1 - num.size), num]
    D = np.array([[b[0]]])
    b = b[1:] - b[0] * den[1:]
    A = np.zeros((n, n))
    A[0] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = b[None, :]
    return A, B, C, D


def tf_bode(name: str, u, y, num, den, delay: float, Ts: float, *, title: str,
            unit: str = "") -> list[Figure]:
    from heli_id.kinds.frf import estimator as frf
    from heli_id.kinds.ss import zoh

    if np.ptp(u) == 0:                    # a step from rest at the first sample: no spectrum
        return []
    est = frf.spa(u, y, Ts)
    A, B, C, D = tf_state_space(num, den)
    Ad, Bd = zoh(A, B, Ts)
    G = frf.response(Ad, Bd, C, D, est.freq_hz, Ts)[:, 0, 0]
    G = G * np.exp(-2j * np.pi * est.freq_hz * delay)
    return bode_figures(name, est.freq_hz, est.G, est.stderr,
                        [("model (ZOH at Ts)", est.freq_hz, G)],
                        title=f"{title} (spa, resolution {est.resolution_hz:.3g} Hz)",
                        coherence=est.coherence, unit=unit)


def arx_bode(name: str, u, y, A_poly, B_poly, Ts: float, *, title: str,
             unit: str = "") -> list[Figure]:
    """B(q⁻¹)/A(q⁻¹) at z = e^{jωTs} over the spa estimate of (u, y) at the same Ts."""
    from heli_id.kinds.frf import estimator as frf

    if np.ptp(u) == 0:
        return []
    est = frf.spa(u, y, Ts)
    zi = np.exp(-2j * np.pi * est.freq_hz * Ts)            # z⁻¹
    G = (np.polyval(np.asarray(B_poly, float)[::-1], zi)
         / np.polyval(np.asarray(A_poly, float)[::-1], zi))
    return bode_figures(name, est.freq_hz, est.G, est.stderr, [("ARX model", est.freq_hz, G)],
                        title=f"{title} (spa, resolution {est.resolution_hz:.3g} Hz)",
                        coherence=est.coherence, unit=unit)
