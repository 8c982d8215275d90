"""Linear recursions at the speed of matrix products, in numpy: the sampled state-space filter
``z_k = Φ z_(k−1) + G_0 v_k + G_1 v_(k−1)`` and a drop-in for the direct-form ``lfilter``.

Here rather than ``scipy.signal``, whose import alone (1–3 s with scipy 1.17, which processes
its docstrings at import) costs more than a small fit's numbers; and a Python loop over the
samples would cost more again on long records.

Method (blocked recursion)
--------------------------
The record is cut into blocks of L samples. Inside a block the forced response from a zero
start is a lower block-triangular Toeplitz product, ``F_b = W_b·T`` with T built from the powers
Φ^0 … Φ^(L−1) (one matrix product for all blocks at once); the states at the blocks' ends obey
the same recursion with Φ^L over ⌈n/L⌉ steps, solved by the same method (a recursion of depth
log_L n); each block then adds Φ^(j+1)·s_b of its start state. Every sample is the sum of the
same terms as in the sequential loop, grouped differently: the rounding is that of the loop
(relative 1e-15 … 1e-13 on stable filters), and no power beyond Φ^L is ever formed by squaring.

Compiled loop
-------------
Where a C compiler is there (the one :mod:`heli_id.solvers.compiled` finds; none with
``HELI_ID_NO_COMPILE=1``) the sequential loop itself runs as a 20-line C function, built once
into the kernel cache (``$HELI_ID_CACHE``, a file named by the hash of its source, the compiler
and the machine, moved into place atomically) and called through ctypes: several times faster
than the blocked products on a 2-state filter. Both give the same numbers to rounding.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import sys

import numpy as np

BLOCK = 16
MAX_STATES = 64
_C = r"""
int heli_held_recursion(const double* Phi, const double* G0, const double* G1,
                        const double* z0, const double* v, long long n, int N, double* Z) {
  /* Z_k = Phi Z_(k-1) + G0 v_k + G1 v_(k-1), Z_(-1) = z0, v_(-1) = 0; Z row-major n x N */
  double z[%(m)d], zn[%(m)d];
  double vp = 0.0;
  long long k;
  int r, c;
  if (N > %(m)d) return 1;
  for (r = 0; r < N; ++r) z[r] = z0[r];
  for (k = 0; k < n; ++k) {
    const double vk = v[k];
    for (r = 0; r < N; ++r) {
      double acc = G0[r] * vk + G1[r] * vp;
      const double* row = Phi + r * N;
      for (c = 0; c < N; ++c) acc += row[c] * z[c];
      zn[r] = acc;
    }
    for (r = 0; r < N; ++r) { z[r] = zn[r]; Z[k * N + r] = zn[r]; }
    vp = vk;
  }
  return 0;
}

int heli_state_recursion(const double* Phi, const double* W, const double* z0, long long n,
                         int N, double* Z) {
  /* Z_k = Phi Z_(k-1) + W_k, Z_(-1) = z0; W and Z row-major n x N */
  double z[%(m)d], zn[%(m)d];
  long long k;
  int r, c;
  if (N > %(m)d) return 1;
  for (r = 0; r < N; ++r) z[r] = z0[r];
  for (k = 0; k < n; ++k) {
    for (r = 0; r < N; ++r) {
      double acc = W[k * N + r];
      const double* row = Phi + r * N;
      for (c = 0; c < N; ++c) acc += row[c] * z[c];
      zn[r] = acc;
    }
    for (r = 0; r < N; ++r) { z[r] = zn[r]; Z[k * N + r] = zn[r]; }
  }
  return 0;
}

int heli_state_recursion_cols(const double* Phi, const double* W, const double* z0,
                              long long n, int N, long long K, double* Z) {
  /* K columns of one system: Z_k = Phi Z_(k-1) + W_k, Z_(-1) = z0; W, Z row-major
     n x N x K, z0 N x K (the sensitivities of every parameter of a state-space fit) */
  long long k, j;
  int r, c;
  for (k = 0; k < n; ++k) {
    const double* prev = k ? Z + (k - 1) * N * K : z0;
    double* out = Z + k * N * K;
    const double* w = W + k * N * K;
    for (r = 0; r < N; ++r) {
      double* o = out + r * K;
      const double* row = Phi + r * N;
      for (j = 0; j < K; ++j) o[j] = w[r * K + j];
      for (c = 0; c < N; ++c) {
        const double a = row[c];
        const double* pc = prev + c * K;
        if (a != 0.0) for (j = 0; j < K; ++j) o[j] += a * pc[j];
      }
    }
  }
  return 0;
}

int heli_held_recursion_many(const double* Phi, const double* G0, const double* G1,
                             const double* z0, const double* v, long long n, int N,
                             long long K, double* Z) {
  /* K systems driven by one input v: Phi K x N x N, G0, G1, z0 K x N, Z K x n x N */
  long long j;
  for (j = 0; j < K; ++j) {
    int e = heli_held_recursion(Phi + j * N * N, G0 + j * N, G1 + j * N, z0 + j * N, v, n, N,
                                Z + j * n * N);
    if (e) return e;
  }
  return 0;
}
""" % {"m": MAX_STATES}
_kernel: list = []          # [{kind: function} or None], resolved once per process


def _cache_root() -> str:
    return os.path.join(os.environ.get("HELI_ID_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "heli-id"), "kernels-c")


def _build() -> str | None:
    """The shared library's path, compiled once into the kernel cache and, as the grey-box
    kernels are, verified by its SHA-256 before every load in a folder that is this user's
    alone (:mod:`heli_id.solvers.compiled`); None without a compiler or on failure."""
    import tempfile

    from heli_id.solvers.compiled import (FLAGS, compile_into_cache, compiler_id,
                                          find_compiler, private_folder,
                                          verified_library)

    cc = find_compiler()
    if cc is None:
        return None
    key = hashlib.sha256("|".join([_C, compiler_id(cc), *FLAGS, platform.machine(),
                                   sys.platform]).encode()).hexdigest()[:32]
    folder = _cache_root()
    trusted = private_folder(folder)
    target = os.path.join(folder, f"rec_{key}.so")
    if trusted and verified_library(target):
        return target
    src = os.path.join(tempfile.mkdtemp(prefix="heli-id-build-"), "rec.c")   # private (0700)
    with open(src, "w") as fh:
        fh.write(_C)
    return compile_into_cache(cc, src, target, trusted)


def _compiled(kind: str = "held"):
    """The compiled loop of ``kind`` (held: one system, many: K systems of one input, state:
    a vector input, cols: K vector inputs of one system), or None."""
    if not _kernel:
        fns = None
        try:
            lib = _build()
            if lib is not None:
                dll = ctypes.CDLL(lib)
                dp, ll, i = ctypes.POINTER(ctypes.c_double), ctypes.c_longlong, ctypes.c_int
                fns = {"held": dll.heli_held_recursion, "many": dll.heli_held_recursion_many,
                       "state": dll.heli_state_recursion,
                       "cols": dll.heli_state_recursion_cols}
                fns["held"].argtypes = [dp, dp, dp, dp, dp, ll, i, dp]
                fns["many"].argtypes = [dp, dp, dp, dp, dp, ll, i, ll, dp]
                fns["state"].argtypes = [dp, dp, dp, ll, i, dp]
                fns["cols"].argtypes = [dp, dp, dp, ll, i, ll, dp]
                for fn in fns.values():
                    fn.restype = ctypes.c_int
        except (OSError, AttributeError):
            fns = None
        _kernel.append(fns)
    return None if _kernel[0] is None else _kernel[0][kind]


def _run_compiled(fn, Phi, G0, G1, z0, v) -> np.ndarray:
    dp = ctypes.POINTER(ctypes.c_double)
    Phi, G0, G1, z0, v = (np.ascontiguousarray(a, float) for a in (Phi, G0, G1, z0, v))
    Z = np.empty((v.size, Phi.shape[0]))
    if fn(*(a.ctypes.data_as(dp) for a in (Phi, G0, G1, z0, v)), v.size, Phi.shape[0],
          Z.ctypes.data_as(dp)):
        raise RuntimeError("the compiled recursion failed")
    return Z


def _powers(Phi: np.ndarray, L: int) -> np.ndarray:
    """Φ^0 … Φ^L, shape (L + 1, N, N)."""
    N = Phi.shape[0]
    P = np.empty((L + 1, N, N))
    P[0] = np.eye(N)
    for j in range(1, L + 1):
        P[j] = P[j - 1] @ Phi
    return P


def _sequential(Phi: np.ndarray, W: np.ndarray, z0: np.ndarray) -> np.ndarray:
    Z = np.empty_like(W)
    z = z0
    for k in range(W.shape[0]):
        z = Phi @ z + W[k]
        Z[k] = z
    return Z


def state_recursion(Phi, W, z0=None, block: int = BLOCK) -> np.ndarray:
    """Z (n × N) with ``Z_k = Φ Z_(k−1) + W_k``, ``Z_(−1) = z0`` (zero by default): the
    compiled loop when there is one, else the blocked products."""
    Phi = np.asarray(Phi, float)
    W = np.asarray(W, float)
    n, N = W.shape
    z0 = np.zeros(N) if z0 is None else np.asarray(z0, float).reshape(N)
    fn = _compiled("state") if n > 2 * block and 0 < N <= MAX_STATES else None
    if fn is None:
        return _blocked(Phi, W, z0, block)
    dp = ctypes.POINTER(ctypes.c_double)
    Phi, W, z0 = (np.ascontiguousarray(a, float) for a in (Phi, W, z0))
    Z = np.empty((n, N))
    if fn(*(a.ctypes.data_as(dp) for a in (Phi, W, z0)), n, N, Z.ctypes.data_as(dp)):
        raise RuntimeError("the compiled recursion failed")
    return Z


def state_recursion_cols(Phi, W, z0) -> np.ndarray:
    """Z (n × N × K) with ``Z_k = Φ Z_(k−1) + W_k``, ``Z_(−1) = z0`` (N × K): K recursions of
    one Φ at once (the compiled loop, Φ's zeros skipped; else one :func:`state_recursion`
    per column)."""
    Phi = np.asarray(Phi, float)
    W = np.asarray(W, float)
    n, N, K = W.shape
    z0 = np.asarray(z0, float).reshape(N, K)
    fn = _compiled("cols") if n and K and N <= MAX_STATES else None
    if fn is None:
        out = np.empty((n, N, K))
        for j in range(K):
            out[:, :, j] = state_recursion(Phi, W[:, :, j], z0[:, j])
        return out
    dp = ctypes.POINTER(ctypes.c_double)
    Phi, W, z0 = (np.ascontiguousarray(a, float) for a in (Phi, W, z0))
    Z = np.empty((n, N, K))
    if fn(*(a.ctypes.data_as(dp) for a in (Phi, W, z0)), n, N, K, Z.ctypes.data_as(dp)):
        raise RuntimeError("the compiled recursion failed")
    return Z


def _blocked(Phi, W, z0, block: int) -> np.ndarray:
    n, N = W.shape
    if n <= 2 * block:
        return _sequential(Phi, W, z0)
    L = block
    nb = -(-n // L)
    Wb = np.zeros((nb * L, N))
    Wb[:n] = W
    P = _powers(Phi, L)
    i, j = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    # T[(i, c), (j, r)] = Φ^(j−i)[r, c] for i ≤ j
    T4 = np.where((j >= i)[:, :, None, None], P[np.clip(j - i, 0, L)], 0.0)   # (i, j, r, c)
    T = T4.transpose(0, 3, 1, 2).reshape(L * N, L * N)
    F = (Wb.reshape(nb, L * N) @ T).reshape(nb, L, N)
    ends = _blocked(P[L], F[:, -1], z0, block)                # s_(b+1), the blocks' ends
    starts = np.vstack([z0[None, :], ends[:-1]])
    Q = P[1:].transpose(2, 0, 1).reshape(N, L * N)            # Q[c, (j, r)] = Φ^(j+1)[r, c]
    Z = F + (starts @ Q).reshape(nb, L, N)
    return Z.reshape(nb * L, N)[:n]


def held_input_states(Phi, G0, G1, v, z0=None) -> np.ndarray:
    """States of ``z_k = Φ z_(k−1) + G_0 v_k + G_1 v_(k−1)`` (v_(−1) = 0, z_(−1) = z0, zero by
    default): the compiled loop when there is one, else the blocked products."""
    Phi = np.asarray(Phi, float)
    v = np.asarray(v, float)
    N = Phi.shape[0]
    G0 = np.asarray(G0, float).reshape(N)
    G1 = np.zeros(N) if G1 is None else np.asarray(G1, float).reshape(N)
    z0 = np.zeros(N) if z0 is None else np.asarray(z0, float).reshape(N)
    if v.size > 2 * BLOCK and 0 < N <= MAX_STATES:
        fn = _compiled()
        if fn is not None:
            return _run_compiled(fn, Phi, G0, G1, z0, v)
    W = np.outer(v, G0)
    if np.any(G1) and v.size:
        W[1:] += np.outer(v[:-1], G1)
    return state_recursion(Phi, W, z0)


def held_input_states_many(Phi, G0, G1, v, z0=None) -> np.ndarray:
    """:func:`held_input_states` of K systems driven by one input v (n): Φ (K × N × N), G_0,
    G_1 and z0 (K × N; G_1 and z0 zero when None); returns K × n × N. One compiled call for
    all K when there is a compiler, else one system after the other."""
    Phi = np.ascontiguousarray(Phi, float)
    K, N = Phi.shape[0], Phi.shape[1]
    v = np.ascontiguousarray(v, float)
    G0 = np.ascontiguousarray(np.reshape(G0, (K, N)), float)
    G1 = np.zeros((K, N)) if G1 is None else np.ascontiguousarray(np.reshape(G1, (K, N)), float)
    z0 = np.zeros((K, N)) if z0 is None else np.ascontiguousarray(np.reshape(z0, (K, N)), float)
    fn = _compiled("many") if v.size > 2 * BLOCK and 0 < N <= MAX_STATES else None
    if fn is None:
        return np.stack([held_input_states(Phi[j], G0[j], G1[j], v, z0[j]) for j in range(K)]) \
            if K else np.zeros((0, v.size, N))
    dp = ctypes.POINTER(ctypes.c_double)
    Z = np.empty((K, v.size, N))
    if fn(*(a.ctypes.data_as(dp) for a in (Phi, G0, G1, z0, v)), v.size, N, K,
          Z.ctypes.data_as(dp)):
        raise RuntimeError("the compiled recursion failed")
    return Z


def lfilter(b, a, x, zi=None):
    """``scipy.signal.lfilter(b, a, x[, zi])`` for 1-D x (direct form II transposed, the same
    state convention, so ``zi`` from :func:`lfiltic` carries over): y, or (y, zf) with zi."""
    b = np.atleast_1d(np.asarray(b, float))
    a = np.atleast_1d(np.asarray(a, float))
    x = np.asarray(x, float)
    if a[0] != 1.0:
        b, a = b / a[0], a / a[0]
    K = max(a.size, b.size)
    b = np.r_[b, np.zeros(K - b.size)]
    a = np.r_[a, np.zeros(K - a.size)]
    N = K - 1
    if N == 0:
        y = b[0] * x
        return y if zi is None else (y, np.zeros(0))
    # state s_(k+1) = A s_k + (b_1: − a_1: b_0) x_k,  y_k = s_k[0] + b_0 x_k
    A = np.zeros((N, N))
    A[:, 0] = -a[1:]
    A[:-1, 1:] = np.eye(N - 1)
    g = b[1:] - a[1:] * b[0]
    s0 = np.zeros(N) if zi is None else np.asarray(zi, float).reshape(N)
    S = held_input_states(A, g, None, x, s0) if x.size else np.zeros((0, N))
    y = b[0] * x
    if x.size:
        y = y + np.r_[s0[0], S[:-1, 0]]
    if zi is None:
        return y
    return y, (S[-1] if x.size else s0)


def lfiltic(b, a, y, x=None) -> np.ndarray:
    """``scipy.signal.lfiltic``: the direct-form II transposed state from past outputs y
    (y[0] the most recent) and past inputs x."""
    a = np.atleast_1d(np.asarray(a, float))
    b = np.atleast_1d(np.asarray(b, float))
    N = max(a.size, b.size) - 1
    M = b.size - 1
    K = a.size - 1
    y = np.r_[np.asarray(y, float), np.zeros(max(0, K - np.size(y)))]
    x = np.zeros(M) if x is None else np.asarray(x, float)
    x = np.r_[x, np.zeros(max(0, M - x.size))]
    zi = np.zeros(N)
    for m in range(M):
        zi[m] = np.sum(b[m + 1:] * x[:M - m])
    for m in range(K):
        zi[m] -= np.sum(a[m + 1:] * y[:K - m])
    return zi
