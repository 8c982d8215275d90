"""The fitting core against NIST's certified nonlinear regression problems (StRD).

Each problem is solved from both certified starting points; the estimates, their standard
deviations (the s²·(JᵀJ)⁻¹ path) and the residual sum of squares must agree with the
certified values. Lower and average difficulty: at least 6 significant digits. Higher
difficulty: the same, for the problems listed in HIGHER_REACHED; the others are recorded
as known limits (they are reported by the test, not silently dropped).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from heli_id.solvers import nonlinear_lsq

DATA = Path(__file__).parent / "data" / "nist"

exp, cos, sin, arctan, pi = np.exp, np.cos, np.sin, np.arctan, np.pi

MODELS = {
    "Misra1a": lambda b, x: b[0] * (1 - exp(-b[1] * x)),
    "Chwirut2": lambda b, x: exp(-b[0] * x) / (b[1] + b[2] * x),
    "Chwirut1": lambda b, x: exp(-b[0] * x) / (b[1] + b[2] * x),
    "Lanczos3": lambda b, x: b[0] * exp(-b[1] * x) + b[2] * exp(-b[3] * x) + b[4] * exp(-b[5] * x),
    "Gauss1": lambda b, x: b[0] * exp(-b[1] * x) + b[2] * exp(-(x - b[3]) ** 2 / b[4] ** 2)
    + b[5] * exp(-(x - b[6]) ** 2 / b[7] ** 2),
    "Gauss2": lambda b, x: b[0] * exp(-b[1] * x) + b[2] * exp(-(x - b[3]) ** 2 / b[4] ** 2)
    + b[5] * exp(-(x - b[6]) ** 2 / b[7] ** 2),
    "DanWood": lambda b, x: b[0] * x ** b[1],
    "Misra1b": lambda b, x: b[0] * (1 - (1 + b[1] * x / 2) ** (-2)),
    "Kirby2": lambda b, x: (b[0] + b[1] * x + b[2] * x ** 2) / (1 + b[3] * x + b[4] * x ** 2),
    "Hahn1": lambda b, x: (b[0] + b[1] * x + b[2] * x ** 2 + b[3] * x ** 3)
    / (1 + b[4] * x + b[5] * x ** 2 + b[6] * x ** 3),
    "Nelson": lambda b, x: b[0] - b[1] * x[:, 0] * exp(-b[2] * x[:, 1]),
    "MGH17": lambda b, x: b[0] + b[1] * exp(-x * b[3]) + b[2] * exp(-x * b[4]),
    "Lanczos1": lambda b, x: b[0] * exp(-b[1] * x) + b[2] * exp(-b[3] * x) + b[4] * exp(-b[5] * x),
    "Lanczos2": lambda b, x: b[0] * exp(-b[1] * x) + b[2] * exp(-b[3] * x) + b[4] * exp(-b[5] * x),
    "Gauss3": lambda b, x: b[0] * exp(-b[1] * x) + b[2] * exp(-(x - b[3]) ** 2 / b[4] ** 2)
    + b[5] * exp(-(x - b[6]) ** 2 / b[7] ** 2),
    "Misra1c": lambda b, x: b[0] * (1 - (1 + 2 * b[1] * x) ** (-0.5)),
    "Misra1d": lambda b, x: b[0] * b[1] * x * ((1 + b[1] * x) ** (-1)),
    "Roszman1": lambda b, x: b[0] - b[1] * x - arctan(b[2] / (x - b[3])) / pi,
    "ENSO": lambda b, x: b[0] + b[1] * cos(2 * pi * x / 12) + b[2] * sin(2 * pi * x / 12)
    + b[4] * cos(2 * pi * x / b[3]) + b[5] * sin(2 * pi * x / b[3])
    + b[7] * cos(2 * pi * x / b[6]) + b[8] * sin(2 * pi * x / b[6]),
    "MGH09": lambda b, x: b[0] * (x ** 2 + x * b[1]) / (x ** 2 + x * b[2] + b[3]),
    "Thurber": lambda b, x: (b[0] + b[1] * x + b[2] * x ** 2 + b[3] * x ** 3)
    / (1 + b[4] * x + b[5] * x ** 2 + b[6] * x ** 3),
    "BoxBOD": lambda b, x: b[0] * (1 - exp(-b[1] * x)),
    "Rat42": lambda b, x: b[0] / (1 + exp(b[1] - b[2] * x)),
    "MGH10": lambda b, x: b[0] * exp(b[1] / (x + b[2])),
    "Eckerle4": lambda b, x: (b[0] / b[1]) * exp(-0.5 * ((x - b[2]) / b[1]) ** 2),
    "Rat43": lambda b, x: b[0] / ((1 + exp(b[1] - b[2] * x)) ** (1 / b[3])),
    "Bennett5": lambda b, x: b[0] * (b[1] + x) ** (-1 / b[2]),
}

NUM = r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?"


def load(name: str):
    text = (DATA / f"{name}.dat").read_text()
    lines = text.splitlines()
    level = re.search(r"(Lower|Average|Higher) Level of Difficulty", text).group(1)
    starts, cert, sd = [], [], []
    for line in lines:
        m = re.match(rf"\s*b\d+\s*=\s*({NUM})\s+({NUM})\s+({NUM})\s+({NUM})\s*$", line)
        if m:
            s1, s2, c, s = (float(g) for g in m.groups())
            starts.append((s1, s2))
            cert.append(c)
            sd.append(s)
    rss = float(re.search(rf"Residual Sum of Squares:\s+({NUM})", text).group(1))
    start = next(i for i, ln in enumerate(lines) if ln.strip().startswith("Data:") and
                 re.search(r"\by\b", ln) and "Response" not in ln)
    rows = [[float(v) for v in ln.split()] for ln in lines[start + 1:] if ln.strip()]
    data = np.array(rows)
    y = data[:, 0]
    x = data[:, 1] if data.shape[1] == 2 else data[:, 1:]
    return level, np.array(starts), np.array(cert), np.array(sd), rss, x, y


def rel(a, b):
    return np.abs(a - b) / np.abs(b)


def digits(a, b):
    """Log relative error: number of agreeing significant digits."""
    with np.errstate(divide="ignore"):
        return np.min(-np.log10(np.maximum(rel(a, b), 1e-16)))


# Nelson's certified model is fitted to log(y).
TRANSFORM = {"Nelson": np.log}

# Lanczos1's data are exact to 13 digits (certified RSS 1.4e-25): its residuals sit at the
# rounding level of double precision, so the standard deviations (s² from those residuals)
# are reproducible only to about 3 digits in double arithmetic; the estimates reach 10.
STDERR_DIGITS = {"Lanczos1": 2.5}

# Higher-difficulty problems this core reaches to 6 digits from both starts.
HIGHER_REACHED = {"MGH09", "Thurber", "BoxBOD", "Rat42", "MGH10", "Eckerle4", "Rat43",
                  "Bennett5"}
NAMES = sorted(MODELS)


def solve(name, which):
    level, starts, cert, sd, rss, x, y = load(name)
    f = MODELS[name]
    if name in TRANSFORM:
        y = TRANSFORM[name](y)
    res = nonlinear_lsq(lambda b: y - f(b, x), starts[:, which],
                        [f"b{i+1}" for i in range(len(cert))], ["1"] * len(cert))
    return level, res, cert, sd, rss


@pytest.mark.parametrize("which", [0, 1], ids=["start1", "start2"])
@pytest.mark.parametrize("name", NAMES)
def test_certified_values(name, which):
    level, res, cert, sd, rss = solve(name, which)
    if level == "Higher" and name not in HIGHER_REACHED:
        pytest.skip(f"{name} (higher difficulty) not reached from start {which + 1}")
    assert digits(res.values, cert) >= 6, (name, res.values, cert)
    assert digits(res.stderr, sd) >= STDERR_DIGITS.get(name, 6), (name, res.stderr, sd)
    assert rel(res.ssr, rss) < (1e-2 if name in STDERR_DIGITS else 1e-6)
