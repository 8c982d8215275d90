"""The static nonlinearities of a Hammerstein–Wiener model, with physical parameters, their
values and exact derivatives with respect to the map's input and its parameters.

Maps (x the map's input: an input signal for an input map, the linear block's output z for
the output map; every parameter in x's unit unless said):

- ``deadzone``: f(x) = max(x − upper, 0) + slope_lower·min(x − lower, 0): zero inside the band
  [lower, upper], slope 1 above it, ``slope_lower`` [1] below it;
- ``saturation``: f(x) = min(max(x, lower), upper): the stops ``lower`` and ``upper``;
- ``pwlinear:K``: the piecewise-linear interpolation of the values v_1 … v_K at K fixed break
  points x_1 < … < x_K (from the data's quantiles; linear extrapolation with the end segments'
  slopes); v_K = v_1 + (x_K − x_1), so the parameters are v_1 … v_(K−1);
- ``poly:D``: f(x) = c_0 + x + Σ_(j=2..D) c_j·s·((x/s)^j − x/s), s a fixed scale (the data's
  value of largest magnitude, with its sign): c_0 in x's unit (the map's value at 0: a motor
  whose dead band is not centred on 0), the dimensionless c_2 … c_D (the linear coefficient
  is 1 − Σ c_j);
- ``none``: f(x) = x.

Normalisation (the static gain ambiguity between the blocks)
------------------------------------------------------------
A gain k moved from a map into the linear block (f → f/k, G → k·G) leaves the model's output
unchanged, so one gain per map is fixed: **every map has unit slope where it passes the
signal** — the dead zone's upper slope is 1, the saturation's middle slope is 1, the
piecewise-linear map's mean slope between its outer break points is 1, the polynomial passes
its scale s by s (f(s) − f(0) = s: its mean slope from 0 to the data's extreme is 1, which
holds where a dead band makes the slope at 0 vanish). The linear block carries the whole static gain (its numerator is free), in
the output's unit per input unit; the dead zone's thresholds and the stops keep the units of
the signals they act on (the input's, and the output's for the output map).

Derivatives are exact where they exist (each map is piecewise smooth in x and its
parameters; at a kink the one-sided value of the branch the comparison picks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("deadzone", "saturation", "pwlinear", "poly", "none")


@dataclass(frozen=True)
class MapSpec:
    """A map's structure: its kind, its order (K break points, degree D) and its fixed
    constants (the break points, the polynomial's scale)."""

    kind: str
    order: int = 0
    breaks: tuple[float, ...] = ()
    scale: float = 1.0

    @property
    def label(self) -> str:
        return f"{self.kind}:{self.order}" if self.kind in ("pwlinear", "poly") else self.kind

    @property
    def names(self) -> list[str]:
        if self.kind == "deadzone":
            return ["lower", "upper", "slope_lower"]
        if self.kind == "saturation":
            return ["lower", "upper"]
        if self.kind == "pwlinear":
            return [f"v_{j}" for j in range(1, self.order)]
        if self.kind == "poly":
            return ["c_0"] + [f"c_{j}" for j in range(2, self.order + 1)]
        return []

    def units(self, xunit: str) -> list[str]:
        if self.kind == "deadzone":
            return [xunit, xunit, "1"]
        if self.kind == "poly":
            return [xunit] + ["1"] * (self.order - 1)
        return [xunit] * len(self.names)

    @property
    def size(self) -> int:
        return len(self.names)


def parse(text: str, what: str = "nonlinearity") -> tuple[str, int]:
    """``deadzone`` | ``saturation`` | ``pwlinear:K`` | ``poly:D`` | ``none`` → (kind, order);
    ValueError with what is wrong."""
    kind, _, order = str(text).strip().partition(":")
    if kind not in KINDS:
        raise ValueError(f"{what} {text!r}: choose deadzone, saturation, pwlinear:K, poly:D "
                         "or none")
    if kind in ("pwlinear", "poly"):
        try:
            k = int(order)
        except ValueError:
            raise ValueError(f"{what} {text!r}: {kind} needs its "
                             f"{'number of break points' if kind == 'pwlinear' else 'degree'}"
                             f" ({kind}:{'K' if kind == 'pwlinear' else 'D'})") from None
        if k < 2 or k > 20:
            raise ValueError(f"{what} {text!r}: {kind}:{k} needs 2 … 20")
        return kind, k
    if order:
        raise ValueError(f"{what} {text!r}: {kind} takes no order")
    return kind, 0


def spec_for(kind: str, order: int, x: np.ndarray) -> MapSpec:
    """The map's structure on data x: pwlinear's break points at the quantiles of x's distinct
    values (the outer ones at its 2nd and 98th percentiles), poly's scale the value of
    largest |x|, signed."""
    x = np.asarray(x, float)
    if kind == "pwlinear":
        v = np.unique(x)
        q = np.quantile(v, np.linspace(0.02, 0.98, order))
        if np.any(np.diff(q) <= 0):
            q = np.linspace(v.min(), v.max(), order)
        return MapSpec(kind, order, tuple(float(b) for b in q))
    if kind == "poly":
        big = float(x[np.argmax(np.abs(x))]) if x.size else 1.0
        return MapSpec(kind, order, scale=big if abs(big) > 1e-12 else 1.0)
    return MapSpec(kind, order)


# ------------------------------------------------------------------ values and derivatives
def evaluate(spec: MapSpec, x, p, derivatives: bool = True):
    """(f(x), ∂f/∂x, ∂f/∂p (n × size)) of the map with parameters p; without ``derivatives``
    f(x) alone."""
    x = np.asarray(x, float)
    p = np.asarray(p, float)
    fn = _EVAL[spec.kind]
    return fn(spec, x, p, derivatives)


def _none(spec, x, p, d):
    if not d:
        return x.copy()
    return x.copy(), np.ones_like(x), np.zeros((x.size, 0))


def _deadzone(spec, x, p, d):
    lo, up, sl = p
    above, below = x > up, x < lo
    f = np.where(above, x - up, 0.0) + sl * np.where(below, x - lo, 0.0)
    if not d:
        return f
    fx = above.astype(float) + sl * below
    J = np.column_stack([-sl * below, -above.astype(float), np.where(below, x - lo, 0.0)])
    return f, fx, J


def _saturation(spec, x, p, d):
    lo, up = p
    f = np.minimum(np.maximum(x, lo), up)
    if not d:
        return f
    top = x > up
    bottom = (x < lo) & ~top
    fx = (~top & ~bottom).astype(float)
    return f, fx, np.column_stack([bottom.astype(float), top.astype(float)])


def hats(breaks: np.ndarray, x: np.ndarray):
    """(segment index, weight of the right break) of x among the breaks, extrapolated."""
    i = np.clip(np.searchsorted(breaks, x, side="right") - 1, 0, breaks.size - 2)
    w = (x - breaks[i]) / (breaks[i + 1] - breaks[i])
    return i, w


def _pwlinear(spec, x, p, d):
    b = np.asarray(spec.breaks, float)
    v = np.r_[p, p[0] + (b[-1] - b[0])]
    i, w = hats(b, x)
    f = (1 - w) * v[i] + w * v[i + 1]
    if not d:
        return f
    fx = (v[i + 1] - v[i]) / (b[i + 1] - b[i])
    H = np.zeros((x.size, b.size))
    rows = np.arange(x.size)
    H[rows, i] += 1 - w
    H[rows, i + 1] += w
    J = H[:, :-1].copy()
    J[:, 0] += H[:, -1]                   # v_K = v_1 + (x_K − x_1)
    return f, fx, J


def _poly(spec, x, p, d):
    s = spec.scale
    xs = x / s
    pw = np.column_stack([xs ** j - xs for j in range(2, spec.order + 1)])
    f = p[0] + x + s * (pw @ p[1:])
    if not d:
        return f
    dpw = np.column_stack([j * xs ** (j - 1) - 1.0 for j in range(2, spec.order + 1)])
    return f, 1.0 + dpw @ p[1:], np.column_stack([np.ones_like(x), s * pw])


_EVAL = {"none": _none, "deadzone": _deadzone, "saturation": _saturation,
         "pwlinear": _pwlinear, "poly": _poly}


# ------------------------------------------------------------------ starts
def identity_params(spec: MapSpec, x) -> np.ndarray:
    """The parameters that make the map pass its data unchanged (or nearly: the dead zone
    with a band of zero width at 0, the stops just outside the data)."""
    x = np.asarray(x, float)
    if spec.kind == "deadzone":
        return np.array([0.0, 0.0, 1.0])
    if spec.kind == "saturation":
        span = float(np.ptp(x)) or 1.0
        return np.array([x.min() - span, x.max() + span])
    if spec.kind == "pwlinear":
        return np.asarray(spec.breaks[:-1], float)
    if spec.kind == "poly":
        return np.zeros(spec.order)
    return np.zeros(0)


def threshold_starts(spec: MapSpec, x, levels: int = 6) -> list[np.ndarray]:
    """The multi-start of a map's thresholds or limits from the data's quantiles: the dead
    zone's (lower, upper) over pairs of quantiles of x's distinct values and 0 (lower ≤
    upper, lower slope 1), the saturation's limits at the data's extremes and inner quantiles
    (each limit also placed beyond the data: a stop that is never reached); the identity for
    the other maps."""
    x = np.asarray(x, float)
    if spec.kind not in ("deadzone", "saturation"):
        return [identity_params(spec, x)]
    v = np.unique(x)
    span = float(np.ptp(v)) or 1.0
    if spec.kind == "deadzone":
        qs = np.unique(np.round(np.r_[0.0, np.quantile(v, np.linspace(0.0, 1.0, levels + 2)
                                                       [1:-1])], 12))
        return [np.array([lo, up, 1.0]) for lo in qs for up in qs if lo <= up]
    lows = [v.min() - span, v.min(), float(np.quantile(v, 0.05))]
    highs = [v.max() + span, v.max(), float(np.quantile(v, 0.95))]
    return [np.array([lo, up]) for lo in lows for up in highs if lo < up]


def band(spec: MapSpec, x, p, cov, k: float = 1.96) -> np.ndarray:
    """± k standard errors of f(x) from the parameters' covariance (the delta method with the
    exact ∂f/∂p); an infinite variance gives no band there (NaN)."""
    cov = np.asarray(cov, float)
    if not spec.size:
        return np.zeros(np.size(x))
    _, _, J = evaluate(spec, x, p)
    with np.errstate(invalid="ignore"):
        live = np.abs(J) > 0
        cz = np.where(np.isfinite(cov), cov, 0.0)
        var = np.einsum("ij,jk,ik->i", J, cz, J)
        bad = (~np.isfinite(np.diag(cov)))[None, :] & live
        var = np.where(bad.any(axis=1), np.nan, var)
    return k * np.sqrt(np.clip(var, 0, None))
