"""Carry-over of a grey-box fit to data it has not seen (issue 37): a record with a known truth
in the LAAS structure (the CTU lab's values, on the step inputs of its meas3b log), fitted on
its first two thirds from rest, validated on the last third. With the structure right, the
window's fit carries over as well as the truth does; the losses on the real meas3b (a window
fit against the lab's parameters, fitted on all of it) come from what the structure misses,
not from the fit's rules (the study of issue 37's closing note)."""

from __future__ import annotations

import numpy as np

from heli_id.io.csv import write_csv
from heli_id.io.load import load_records
from heli_id.models.modelfile import model_for
from heli_id.kinds.greybox.validation import validate_greybox_record
from heli_id.workflows.runner import run_experiment

from conftest import within

TRUTH = dict(cl=0.20246, bl=0.10316, ae1=1.36231, ae2=-0.37872, ce=0.044697, be=0.11631,
             at=-0.46380, ct=0.0076276, bt=0.96212)
#: meas3b's inputs: (from t [s], Fs, Fd), held until the next
STEPS = [(0.0, 0.0, 0.0), (2.0, 0.4, 0.0), (4.0, 0.4, 0.2), (6.5, 0.4, -1.0),
         (9.8, 0.4, 1.0), (12.0, 0.4, 0.0)]


def laas(p):
    def f(_, x, fs, fd):
        tr, dtr, e, de, pi, dpi = x
        return [dtr, -p["cl"] * dtr - p["bl"] * np.cos(e) * np.sin(pi) * fs,
                de, -p["ae1"] * np.sin(e) - p["ae2"] * np.sin(e) * np.cos(pi) - p["ce"] * de
                + p["be"] * np.cos(pi) * fs,
                dpi, -p["at"] * np.cos(e) * np.sin(pi) - p["ct"] * dpi + p["bt"] * fd]
    return f


def flight(path, seed=1, dt=0.02, t_end=14.64, noise=0.0015):
    """The truth by scipy's adaptive integrator, step by step (the inputs are constant between
    their switches, which fall on samples), from rest; white encoder noise [rad]."""
    from scipy.integrate import solve_ivp

    t = np.round(np.arange(0, t_end + dt / 2, dt), 9)
    X, x = np.zeros((t.size, 6)), np.zeros(6)
    U = np.zeros((t.size, 2))
    ends = [s[0] for s in STEPS[1:]] + [t[-1] + dt]
    for (t0, fs, fd), t1 in zip(STEPS, ends):
        k = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        sol = solve_ivp(laas(TRUTH), (t0, min(t1, t[-1])), x, t_eval=t[k], args=(fs, fd),
                        rtol=1e-10, atol=1e-12)
        X[k], U[k] = sol.y.T, (fs, fd)
        x = solve_ivp(laas(TRUTH), (t0, t1), x, args=(fs, fd), rtol=1e-10, atol=1e-12).y[:, -1]
    y = X[:, [0, 2, 4]] + noise * np.random.default_rng(seed).standard_normal((t.size, 3))
    write_csv(path, {"t [s]": t, "Fs": U[:, 0], "Fd": U[:, 1], "travel": y[:, 0],
                     "elev": y[:, 1], "pitch": y[:, 2]})
    return str(path)


def test_a_window_fit_carries_over_as_the_truth(tmp_path):
    data = flight(tmp_path / "laas.csv")
    split = 14.64 * 2 / 3
    out = run_experiment("greybox", [data], options={
        "model": "quanser-laas", "x0": "zero", "t_end": split, "validate": [data],
        "validate_t_start": split, "validate_x0": "estimate"}).result
    p = out.parameters
    for k, v in TRUTH.items():
        # ct (0.008 1/s) is the one the record hardly determines: its standard error only
        rel = None if k == "ct" else 0.1
        assert within(p[k].value, v, p[k].stderr, rel=rel), (k, p[k].value, p[k].stderr)
    model = model_for("quanser-laas")
    (vrec,) = load_records(data)
    truth_rec, _ = validate_greybox_record(model, TRUTH, vrec.window(split, None), "estimate",
                                           np.zeros(6))
    fitted, truth = out.diagnostics["validation_fit_percent"], truth_rec.fit_percent
    for k in ("travel", "elev", "pitch"):
        assert fitted[k] > truth[k] - 1.0, (fitted, truth)
