"""Where a measured output rests and the model moves it (heli_id.solvers.rests): a stop found
where the truth has one, at its times; silence on a settled output the model also holds, and
on the same record without the stop; the warning of a fit and of a validation."""

from __future__ import annotations

import re

import numpy as np

from heli_id import experiments
from heli_id.solvers.rests import held_stretches, rests

from conftest import make_record

Q = 2 * np.pi / 4096        # an encoder's count [rad]


def plant(u: np.ndarray, T: float) -> np.ndarray:
    """y of 2/(s² + 0.8 s + 4)·(0.5 s + 2) for the held input u (ZOH, from rest)."""
    from scipy.signal import cont2discrete, dlsim, tf2ss

    A, B, C, D = tf2ss([0.5, 2.0], [1.0, 0.8, 4.0])
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, D), T, method="zoh")
    return dlsim((Ad, Bd, Cd, Dd, T), u)[1].ravel()


def stop_record(stop: bool, seed: int = 3, n: int = 2000, T: float = 0.02):
    """A random binary input for 16 s, then the input held at −1 for 24 s: the output would
    swing to −0.5 rad, and a stop (``stop``) holds it at 0. Measured through an encoder."""
    rng = np.random.default_rng(seed)
    k = int(0.4 * n)
    u = np.r_[np.repeat(np.sign(rng.standard_normal(k // 25)), 25)[:k], -np.ones(n - k)]
    y = plant(u, T) + 0.002 * rng.standard_normal(n)
    if stop:
        y = np.maximum(y, 0.0)
    return np.arange(n) * T, u, np.round(y / Q) * Q


def test_a_rest_is_found_where_the_record_stays_within_its_band():
    y = np.r_[np.linspace(0, 1, 300), np.full(500, 1.0), np.linspace(1, 0, 200)]
    (s, e), = rests(y, 0.01, 100)
    assert abs(s - 297) <= 3 and abs(e - 800) <= 3


def test_a_stop_is_found_at_its_times_and_only_there():
    t, u, y = stop_record(stop=True)
    free = plant(u, t[1] - t[0])                      # the truth without the stop
    held = held_stretches(t, y, free)
    assert len(held) == 1
    (h,) = held
    at_stop = t[np.flatnonzero(free > 0)[-1] + 1]     # the truth held by the stop from here
    assert abs(h.t0 - at_stop) < 0.5 and abs(h.t1 - t[-1]) < 0.05, (h, at_stop)
    assert h.value == 0.0
    np.testing.assert_allclose(h.moves, np.ptp(free[t >= h.t0]), rtol=0.02)
    # the model that has the stop holds the output there too: nothing to say
    assert held_stretches(t, y, np.maximum(free, 0.0)) == []


def test_a_settled_output_the_model_also_holds_is_not_said():
    T, n = 0.02, 2000
    u = np.r_[np.zeros(100), np.ones(n - 100)]
    y = np.round(plant(u, T) / Q) * Q                  # settles to 0.5 rad and rests there
    t = np.arange(n) * T
    assert rests(y, 2 * Q, 200)                         # it does rest ...
    assert held_stretches(t, y, plant(u, T)) == []      # ... and the model rests with it


def _fit_tf(t, u, y):
    rec = make_record({"t": t, "u1": u, "y_elev": y})
    opts = {"poles": 2, "zeros": 1}
    return experiments.get("tf").fit([rec], options=opts)


def test_a_fit_through_a_stop_says_so_and_the_free_record_does_not():
    t, u, y = stop_record(stop=True)
    r = _fit_tf(t, u, y)
    said = [w for w in r.warnings if "rests" in w]
    assert len(said) == 1, r.warnings
    m = re.search(r"rests over t = ([\d.]+)–([\d.]+) s .* moves it by up to [\d.]+ MU", said[0])
    assert m, said[0]
    free = plant(u, t[1] - t[0])
    at_stop = t[np.flatnonzero(free > 0)[-1] + 1]
    assert abs(float(m.group(1)) - at_stop) < 1.0 and float(m.group(2)) > t[-1] - 0.05
    assert "--t-start/--t-end" in said[0]
    t, u, y = stop_record(stop=False)
    r = _fit_tf(t, u, y)
    assert not [w for w in r.warnings if "rests" in w], r.warnings


def test_a_validation_record_held_by_a_stop_is_said(tmp_path):
    from heli_id.io.csv import write_csv
    from heli_id.workflows.runner import run_experiment

    paths = []
    for stop in (False, True):
        t, u, y = stop_record(stop=stop, seed=5)
        paths.append(str(tmp_path / f"stop_{stop}.csv"))
        write_csv(paths[-1], {"t": t, "u1": u, "y_elev": y})
    r = run_experiment("tf", [paths[0]], options={"poles": 2, "zeros": 1, "validate": paths[1]})
    said = [w for w in r.result.warnings if "rests" in w]
    assert len(said) == 1 and said[0].startswith(paths[1]), r.result.warnings
    assert "--validate-t-start/--validate-t-end" in said[0]
    r = run_experiment("tf", [paths[0]], options={"poles": 2, "zeros": 1, "validate": paths[0]})
    assert not [w for w in r.result.warnings if "rests" in w], r.result.warnings
    # heli-id validate of the file on the held record says it too, in its own options
    from heli_id import api

    api.fit("tf", paths[0], poles=2, zeros=1).to_params(tmp_path / "tf.toml")
    said = [w for w in api.validate(tmp_path / "tf.toml", paths[1]).warnings if "rests" in w]
    assert len(said) == 1 and "(--t-start/--t-end)" in said[0], said
    assert not [w for w in api.validate(tmp_path / "tf.toml", paths[0]).warnings if "rests" in w]
