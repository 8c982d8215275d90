"""The linear block of a Hammerstein–Wiener model and its exact forward sensitivities.

Continuous time (``--time continuous``)
---------------------------------------
z = Σ_i B_i(s)/A(s)·e^(−sτ)·w_i, A(s) = s^N + a_1 s^(N−1) + … + a_N, B_i(s) = b_i0 s^M + … +
b_iM, each map output w_i held between samples (zero-order hold), the same exact ZOH recursion
as ``fit tf`` (:func:`heli_id.kinds.tf.zoh.sampled_states`: the states ξ^(m) of 1/A with
the fractional-delay blocks, run by :mod:`heli_id.solvers.recursion`): z_k = Σ_i Σ_m b_im
ξ_i^(M−m)[k]. The initial state (``x0 = "estimate"``): the free response e₁ᵀΦ^k·s of the sampled
1/A from the state s (N numbers per record; its span is every free response of the block).

Sensitivities, exact: ∂ξ/∂a_j is a state of the augmented continuous system
(ξ, η)' = [[A_c, 0], [∂A_c/∂a_j, A_c]]·(ξ, η) + (e_N, 0)·w, sampled exactly by the same ZOH
(its matrix exponential), so ∂z/∂a_j is the sampled derivative itself, not a derivative of a
continuous approximation; ∂ξ/∂τ from ∂Γ_0/∂τ = −e^(A(1−f)T)·e_N = −∂Γ_1/∂τ (τ = (d + f)T); the
map parameters' ∂w/∂η are filtered through B_i/A by the same recursion (z is linear in w).

Discrete time (``--time discrete``)
-----------------------------------
A(q) z = Σ_i B_i(q) q^(−nk) w_i with A(q) = 1 + a_1 q⁻¹ + … + a_N q⁻ᴺ, B_i(q) = b_i0 + … +
b_iM q⁻ᴹ, nk ≥ 1 samples (1 + the delay in samples); the initial conditions a free response
of 1/A(q) (N numbers per record, the filter's state). Sensitivities of the recursion:
∂z/∂a_j = −q^(−j)z/A(q), ∂z/∂b_il = q^(−nk−l)w_i/A(q), the initial state's columns the free
responses of the unit states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heli_id.solvers.recursion import held_input_states, lfilter, state_recursion
from heli_id.kinds.tf.zoh import companion, expm_small, sampled_states, zoh_blocks


def _split_delay(T: float, delay: float) -> tuple[int, float]:
    d = int(math.floor(delay / T + 1e-12))
    f = delay / T - d
    return d, (0.0 if f < 1e-12 else f)


def _held(w: np.ndarray, d: int) -> np.ndarray:
    """q_k = w_(k−1−d): the held input as the ZOH recursion takes it."""
    return np.r_[np.zeros(d + 1), w][:w.size]


def zoh_general(Ac: np.ndarray, bc: np.ndarray, T: float, f: float):
    """(Φ, Γ_0, Γ_1) of ẋ = A_c x + b_c w(t − fT) with w held, over one period."""
    N = Ac.shape[0]
    Mx = np.zeros((N + 1, N + 1))
    Mx[:N, :N] = Ac
    Mx[:N, N] = bc
    if f <= 0.0:
        E = expm_small(Mx * T)
        return E[:N, :N], E[:N, N].copy(), np.zeros(N)
    E1, E2 = expm_small(Mx * (1 - f) * T), expm_small(Mx * f * T)
    return E1[:N, :N] @ E2[:N, :N], E1[:N, N].copy(), E1[:N, :N] @ E2[:N, N]


def augmented(A, j: int) -> tuple[np.ndarray, np.ndarray]:
    """The continuous system of (ξ, ∂ξ/∂a_j): its matrix and input vector."""
    Ac = companion(A)
    N = Ac.shape[0]
    E = np.zeros((N, N))
    E[-1, N - j] = -1.0                       # A_c[-1, N − j] = −a_j
    Aa = np.block([[Ac, np.zeros((N, N))], [E, Ac]])
    ba = np.zeros(2 * N)
    ba[N - 1] = 1.0
    return Aa, ba


@dataclass(frozen=True)
class Continuous:
    """The continuous-time block (module doc): N poles, M zeros, sample time T [s]."""

    N: int
    M: int
    T: float
    time = "continuous"

    def columns(self, A, delay: float, w) -> np.ndarray:
        """∂z/∂b (n × (M + 1)): the states ξ^(M) … ξ^(0) driven by w."""
        return sampled_states(np.asarray(A, float), np.asarray(w, float), self.T,
                              delay)[:, self.M::-1]

    def forced(self, A, b, delay: float, w) -> np.ndarray:
        return self.columns(A, delay, w) @ np.asarray(b, float)

    def free(self, A, s, n: int) -> np.ndarray:
        Phi = zoh_blocks(np.asarray(A, float), self.T)[0]
        s = np.asarray(s, float)
        X = np.vstack([s[None, :], state_recursion(Phi, np.zeros((n - 1, self.N)), s)])
        return X[:, 0]

    def forced_sens(self, A, b, delay: float, w):
        """(z_i, ∂z_i/∂a (n × N), ∂z_i/∂b (n × (M + 1)), ∂z_i/∂τ (n))."""
        A, b, w = np.asarray(A, float), np.asarray(b, float), np.asarray(w, float)
        N, M, T = self.N, self.M, self.T
        d, f = _split_delay(T, delay)
        q = _held(w, d)
        X = sampled_states(A, w, T, delay)
        Zb = X[:, M::-1]
        da = np.empty((w.size, N))
        for j in range(1, N + 1):
            Phi, G0, G1 = zoh_general(*augmented(A, j), T, f)
            Xa = held_input_states(Phi, G0, G1, q)
            da[:, j - 1] = Xa[:, N:][:, M::-1] @ b
        Ac = companion(A)
        g = expm_small(Ac * ((1 - f) * T))[:, -1]                 # e^(A(1−f)T)·e_N
        Phi0 = zoh_blocks(A, T, f)[0]
        Xt = held_input_states(Phi0, -g, g, q)
        return Zb @ b, da, Zb, Xt[:, M::-1] @ b

    def free_sens(self, A, s, n: int):
        """(z_free, ∂/∂a (n × N), ∂/∂s (n × N))."""
        A, s = np.asarray(A, float), np.asarray(s, float)
        N, T = self.N, self.T
        Phi = zoh_blocks(A, T)[0]
        zero = np.zeros((n - 1, 2 * N))
        da = np.empty((n, N))
        for j in range(1, N + 1):
            Pa = expm_small(augmented(A, j)[0] * T)
            s0 = np.r_[s, np.zeros(N)]
            Xa = np.vstack([s0[None, :], state_recursion(Pa, zero, s0)])
            da[:, j - 1] = Xa[:, N]
        e1 = np.eye(N)[0]
        R = np.vstack([e1[None, :], state_recursion(Phi.T, np.zeros((n - 1, N)), e1)])
        X = R @ s
        return X, da, R

    def filtered(self, A, b, delay: float, V) -> np.ndarray:
        """B/A·e^(−sτ) applied to each column of V (n × k)."""
        V = np.asarray(V, float)
        return np.column_stack([self.forced(A, b, delay, V[:, c]) for c in range(V.shape[1])]) \
            if V.shape[1] else np.zeros((V.shape[0], 0))


@dataclass(frozen=True)
class Discrete:
    """The discrete-time block (module doc): N poles, M zeros (M + 1 numerator coefficients),
    sample time T [s]; the delay in samples nk = 1 + round(τ/T)."""

    N: int
    M: int
    T: float
    time = "discrete"

    def nk(self, delay: float) -> int:
        return 1 + int(round(delay / self.T))

    def _shift(self, w, k: int) -> np.ndarray:
        return np.r_[np.zeros(k), w][:np.size(w)] if k else np.asarray(w, float)

    def forced(self, A, b, delay: float, w) -> np.ndarray:
        return lfilter(np.asarray(b, float), np.asarray(A, float),
                       self._shift(np.asarray(w, float), self.nk(delay)))

    def free(self, A, s, n: int) -> np.ndarray:
        return lfilter([1.0], np.asarray(A, float), np.zeros(n), zi=np.asarray(s, float))[0]

    def columns(self, A, delay: float, w) -> np.ndarray:
        A, w, k = np.asarray(A, float), np.asarray(w, float), self.nk(delay)
        return np.column_stack([lfilter([1.0], A, self._shift(w, k + m))
                                for m in range(self.M + 1)])

    def forced_sens(self, A, b, delay: float, w):
        db = self.columns(A, delay, w)
        return db @ np.asarray(b, float), None, db, None   # ∂/∂a: :meth:`poles_sens`

    def poles_sens(self, A, z) -> np.ndarray:
        A = np.asarray(A, float)
        return np.column_stack([lfilter([1.0], A, -self._shift(z, j)) for j in range(1, self.N + 1)])

    def free_sens(self, A, s, n: int):
        A = np.asarray(A, float)
        R = np.column_stack([self.free(A, e, n) for e in np.eye(self.N)])
        return R @ np.asarray(s, float), None, R

    def filtered(self, A, b, delay: float, V) -> np.ndarray:
        V = np.asarray(V, float)
        return np.column_stack([self.forced(A, b, delay, V[:, c]) for c in range(V.shape[1])]) \
            if V.shape[1] else np.zeros((V.shape[0], 0))


def block(time: str, N: int, M: int, T: float):
    return (Continuous if time == "continuous" else Discrete)(N, M, float(T))


def frequency_response(time: str, den, num, delay: float, T: float, w) -> np.ndarray:
    """The block's response at ω [rad/s]: B(jω)/A(jω)·e^(−jωτ), or B(e^(jωT))/A(e^(jωT)) with
    its nk samples of delay in discrete time."""
    w = np.asarray(w, float)
    den, num = np.asarray(den, float), np.asarray(num, float)
    if time == "continuous":
        s = 1j * w
        return np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * delay)
    zi = np.exp(-1j * w * T)
    nk = 1 + int(round(delay / T))
    return (np.polyval(num[::-1], zi) * zi ** nk) / np.polyval(den[::-1], zi)
