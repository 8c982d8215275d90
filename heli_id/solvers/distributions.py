"""The two distribution functions the fits report, in plain Python: the χ² survival function
(residual tests' p-values) and the Student-t quantile (confidence intervals).

Here rather than taken from ``scipy.special``/``scipy.stats``: importing scipy costs a small fit
more than its numbers (``scipy.special`` ≈ 0.6 s over numpy with scipy 1.17; ``scipy.stats``
≈ 1.4 s), and two functions of a few scalars do not need it.

- χ²_k survival: Q(k/2, x/2), the regularised upper incomplete gamma function, by its power
  series below a + 1 and by its continued fraction (modified Lentz) above (Numerical Recipes
  §6.2; relative error ~1e-14).
- Student t quantile: Newton's method on the CDF F(t) = ½ + ½·I_(t²/(ν+t²))(½, ν/2) (the
  regularised incomplete beta function by its continued fraction, NR §6.4), from the normal
  quantile (itself Newton on erfc), bisection-safeguarded; for ν ≥ 3000, where the beta
  function's prefactor loses digits, the Cornish-Fisher expansion to 1/ν⁴ (Abramowitz &
  Stegun 26.7.5). Relative error ≤ 1e-11 against scipy's ``stdtrit``.
"""

from __future__ import annotations

import math

_EPS = 1e-16
_TINY = 1e-300


def _gamma_series(a: float, x: float) -> float:
    """P(a, x) by its series (x < a + 1)."""
    term = total = 1.0 / a
    ap = a
    for _ in range(10000):
        ap += 1.0
        term *= x / ap
        total += term
        if abs(term) < abs(total) * _EPS:
            break
    return total * math.exp(-x + a * math.log(x) - math.lgamma(a))


def _lentz(an: float, bn: float, c: float, d: float) -> tuple[float, float, float]:
    """One step of the modified Lentz method for b0 + a1/(b1 + a2/(b2 + …)): the new C, D
    and the factor Δ = C·D the convergent is multiplied by (C, D kept off zero)."""
    d = bn + an * d
    d = 1.0 / (_TINY if abs(d) < _TINY else d)
    c = bn + an / c
    c = _TINY if abs(c) < _TINY else c
    return c, d, c * d


def _gamma_cf(a: float, x: float) -> float:
    """Q(a, x) by its continued fraction (x ≥ a + 1)."""
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, 10000):
        b += 2.0
        c, d, delta = _lentz(-i * (i - a), b, c, d)
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return math.exp(-x + a * math.log(x) - math.lgamma(a)) * h


def chi2_sf(k: float, x: float) -> float:
    """P(χ²_k > x)."""
    if x <= 0:
        return 1.0
    if not math.isfinite(x):
        return 0.0
    a, z = 0.5 * k, 0.5 * x
    return 1.0 - _gamma_series(a, z) if z < a + 1.0 else _gamma_cf(a, z)


def _beta_cf(a: float, b: float, x: float) -> float:
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    d = _TINY if abs(d) < _TINY else d
    d = 1.0 / d
    h = d
    for m in range(1, 10000):
        m2 = 2 * m
        c, d, delta = _lentz(m * (b - m) * x / ((qam + m2) * (a + m2)), 1.0, c, d)
        h *= delta
        c, d, delta = _lentz(-(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)), 1.0, c, d)
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return h


def beta_inc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b)."""
    if x <= 0:
        return 0.0
    if x >= 1:
        return 1.0
    lbt = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x)
           + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _beta_cf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _beta_cf(b, a, 1.0 - x) / b


def _t_central(df: float, t: float) -> float:
    """P(0 ≤ T_ν ≤ |t|) = ½·I_(t²/(ν+t²))(½, ν/2), accurate near t = 0 too."""
    return 0.5 * beta_inc(0.5, 0.5 * df, t * t / (df + t * t))


def t_cdf(df: float, t: float) -> float:
    """P(T_ν ≤ t)."""
    c = _t_central(df, t)
    return 0.5 + c if t >= 0 else 0.5 - c


def _t_pdf(df: float, t: float) -> float:
    return math.exp(math.lgamma(0.5 * (df + 1)) - math.lgamma(0.5 * df)
                    - 0.5 * math.log(df * math.pi)
                    - 0.5 * (df + 1) * math.log1p(t * t / df))


def normal_ppf(p: float) -> float:
    """The standard normal quantile (Newton on ½·erfc(−z/√2))."""
    z = 0.0
    for _ in range(100):
        f = 0.5 * math.erfc(-z / math.sqrt(2.0)) - p
        step = f / (math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi))
        z -= max(-2.0, min(2.0, step))
        if abs(step) < 1e-15 * max(1.0, abs(z)):
            break
    return z


def t_ppf(df: float, p: float) -> float:
    """The Student-t quantile t with P(T_ν ≤ t) = p, 0 < p < 1."""
    if not 0.0 < p < 1.0:
        raise ValueError("p must lie in (0, 1)")
    if p < 0.5:
        return -t_ppf(df, 1.0 - p)
    if p == 0.5:
        return 0.0
    if df >= 3000:         # Cornish-Fisher in 1/ν (error ~ z¹¹/ν⁵ < 1e-11 here)
        z = normal_ppf(p)
        z2 = z * z
        return z * (1 + (z2 + 1) / (4 * df) + (5 * z2 ** 2 + 16 * z2 + 3) / (96 * df ** 2)
                    + (3 * z2 ** 3 + 19 * z2 ** 2 + 17 * z2 - 15) / (384 * df ** 3)
                    + (79 * z2 ** 4 + 776 * z2 ** 3 + 1482 * z2 ** 2 - 1920 * z2 - 945)
                    / (92160 * df ** 4))
    lo, hi = 0.0, 1.0
    while t_cdf(df, hi) < p:
        lo, hi = hi, 2.0 * hi
    t = min(max(normal_ppf(p), lo), hi)
    for _ in range(200):
        f = _t_central(df, t) - (p - 0.5)
        if f > 0:
            hi = t
        else:
            lo = t
        nxt = t - f / _t_pdf(df, t)
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - t) <= 1e-15 * max(1.0, abs(t)):
            return nxt
        t = nxt
    return t
