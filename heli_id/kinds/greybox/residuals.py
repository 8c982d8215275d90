"""A grey-box model's residual tests per output, one rule for ``fit greybox`` and ``heli-id
validate`` of its parameter file (so both say the same of the same residuals).

Each output's residuals (all records together) are tested for whiteness and against **every**
input that moves: the input-residual cross-correlation's joint test
(:func:`heli_id.solvers.residuals.cross_correlation_test`), one p-value per input, each verdict
and warning naming its input. An output is driven by several inputs (the Quanser 3-DOF's
elevation by the sum of its motors, Fs, though it may correlate more with the difference, Fd):
a test against one input only, however chosen, misses what the model lacks of the others.
The figures show the cross-correlation with the input whose test is the most significant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from heli_id.solvers.residuals import (SimulationCheck, Trace, check_simulation,
                                       cross_correlation_test)


@dataclass(kw_only=True)
class OutputResiduals:
    check: SimulationCheck      # fit %, whiteness, rests; its cross-correlation: figure_input's
    tests: dict                 # whiteness_p, correlation_length_samples, input_residual_p
    warnings: list[str]
    figure_input: str


def output_residuals(traces: Sequence[Trace], inputs: Sequence[np.ndarray],
                     names: Sequence[str], unit: str = "") -> OutputResiduals:
    """One output's tests over ``traces`` (their ``u`` unused), ``inputs[k]`` the k-th
    trace's input matrix (samples × inputs, columns ``names``); a constant input is not
    tested (it excites nothing)."""
    plain = [tr._replace(u=None) for tr in traces]
    base = check_simulation(plain, unit=unit)
    e = np.concatenate([tr.y - tr.yhat for tr in plain])
    cross = {}
    for i, name in enumerate(names):
        u = np.concatenate([np.asarray(U)[:, i] for U in inputs])
        if u.size == e.size and np.ptp(u) > 0:
            cross[name] = cross_correlation_test(u, e)
    ac = base.tests["autocorrelation"]
    tests = {"whiteness_p": ac["p_value"]}
    if "correlation_length" in ac:
        tests["correlation_length_samples"] = ac["correlation_length"]
    warnings = list(base.warnings)
    figure_input = names[0] if names else "input"
    checks = dict(base.tests)
    if cross:
        tests["input_residual_p"] = {n: c["p_value"] for n, c in cross.items()}
        warnings += [f"residuals correlate with the input beyond the 99 % band: with {n} "
                     f"(p = {c['p_value']:.2g})" for n, c in cross.items() if not c["independent"]]
        figure_input = min(cross, key=lambda n: cross[n]["p_value"])
        checks["cross_correlation"] = cross[figure_input]
    return OutputResiduals(check=SimulationCheck(base.fit_percent, checks, warnings),
                           tests=tests, warnings=warnings, figure_input=figure_input)
