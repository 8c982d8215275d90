"""Identifiability from the scaled Jacobian.

The columns of J are scaled by the parameters' magnitudes (J·diag|θ|: sensitivity to a
relative change, free of the parameters' units; a parameter at zero is scaled by 1); its
singular values show which combinations of parameters the data see. A column that is
negligible next to the largest (below 1e-10 of it) means the data do not depend on that
parameter at all, as on a plateau where an exponential has died out.
A condition number past ~1e8, or a singular value that is numerically zero, means a
combination is not determined: its right singular vector names the parameters in it.
Nearly parallel pairs of scaled columns (|cos∠(J̃_i, J̃_j)| > 0.999, the *column cosine*, a
property of the design; not the covariance correlation ρ of :attr:`FitResult.correlation`,
though for two parameters alone they agree up to sign) are reported too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CONDITION_LIMIT = 1e8
COSINE_LIMIT = 0.999      # |cos| between two scaled Jacobian columns


@dataclass
class Identifiability:
    condition: float
    singular_values: np.ndarray
    null_directions: list[dict[str, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def identifiable(self) -> bool:
        return not self.null_directions


def singular(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(σ, Vᵀ) of A; for a tall A (twice as many rows as columns and more) from the R factor
    of its Householder QR, as LAPACK's SVD itself starts on such a matrix, without forming
    the m × n factor U that neither the covariance nor the rank needs."""
    m, n = A.shape
    if n and m >= 2 * n:
        A = np.linalg.qr(A, mode="r")
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    return s, Vt


def analyse(J: np.ndarray, names: list[str], values: np.ndarray | None = None) -> Identifiability:
    J = np.asarray(J, float)
    if J.size == 0 or J.shape[1] == 0:
        return Identifiability(1.0, np.array([]))
    if values is not None:
        scale = np.where(np.asarray(values, float) != 0, np.abs(values), 1.0)
        J = J * scale
    norms = np.linalg.norm(J, axis=0)
    warnings: list[str] = []
    top = np.nanmax(norms) if np.isfinite(norms).any() else 0.0
    dead = [names[j] for j in range(J.shape[1])
            if not np.isfinite(norms[j]) or norms[j] <= 1e-10 * top]
    for name in dead:
        warnings.append(f"the data do not depend on {name}: it is not identifiable from this record")
    Js = np.where(np.isfinite(J), J, 0.0)
    sv, Vt = singular(Js)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    nulls: list[dict[str, float]] = []
    if dead:
        nulls.append({n: 1.0 for n in dead})
    # near-null directions among the parameters the data do depend on
    live = [j for j in range(J.shape[1]) if names[j] not in dead]
    sl, Vl = singular(Js[:, live]) if live else ([], None)
    for k in range(len(sl)):
        if sl[k] == 0 or sl[0] / sl[k] > CONDITION_LIMIT:
            v = Vl[k]
            v = v / v[np.argmax(np.abs(v))]
            combo = {names[live[j]]: float(v[j]) for j in range(v.size) if abs(v[j]) > 0.05}
            if combo not in nulls:
                nulls.append(combo)
                c_live = sl[0] / sl[k] if sl[k] > 0 else float("inf")
                warnings.append("near-null direction (condition %.3g): %s are not separable "
                                "from this record" % (c_live, ", ".join(combo)))
    if J.shape[0] > J.shape[1]:
        cosine = column_cosines(Js)
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                c = cosine[i, j]
                if np.isfinite(c) and abs(c) > COSINE_LIMIT and not nulls:
                    warnings.append(f"{names[i]} and {names[j]} move the outputs almost alike "
                                    f"(Jacobian columns' |cos| = {abs(c):.5f}): they are "
                                    "poorly separated")
    return Identifiability(cond, sv, nulls, warnings)


def column_cosines(J: np.ndarray) -> np.ndarray:
    """cos∠(J_i, J_j) of every pair of columns (the Gram matrix of the unit columns; NaN
    for a zero column)."""
    d = np.linalg.norm(J, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        Ju = J / np.where(d > 0, d, np.nan)
    Ju = np.nan_to_num(Ju)
    C = Ju.T @ Ju
    C[:, d == 0] = np.nan
    C[d == 0, :] = np.nan
    return C
