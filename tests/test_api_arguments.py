"""The Python API's keywords checked before any work: a missing or mistyped keyword, an empty
list of logs, a negative seed are each one line (an InputError; a mistyped or missing keyword
also the TypeError Python raises), never a KeyError, AttributeError or numpy's error."""

from __future__ import annotations

from pathlib import Path

import pytest

from heli_id import api
from heli_id.errors import ArgumentError, InputError

LAB = Path(__file__).resolve().parent.parent / "datasets" / "ce150-a"
TRUTH, PRBS = LAB / "truth.toml", LAB / "arx_prbs.csv"


@pytest.mark.parametrize("call, says", [
    (lambda: api.excite("prbs", duration=10, amplitude=0.1), "keyword 'clock' is missing"),
    (lambda: api.excite("multisine", duration=10, amplitude=0.1, f_max=2.0),
     "keyword 'f_min' is missing"),
    (lambda: api.excite("prbs", duration=10, amplitude=0.1, clock=0.1, column=5),
     "keyword 'column' must be a str, not int"),
    (lambda: api.excite("prbs", duration="10", amplitude=0.1, clock=0.1),
     "keyword 'duration' must be a float, not str"),
    (lambda: api.validate(TRUTH, LAB / "arx_prbs_validation.csv", t_start="5"),
     "keyword 't_start' must be a float, not str"),
    (lambda: api.simulate(TRUTH, PRBS, noise=True, seed=1.5), "keyword 'seed' must be an int"),
])
def test_a_mistyped_or_missing_keyword_is_one_line(call, says):
    with pytest.raises(ArgumentError, match=says) as e:
        call()
    assert isinstance(e.value, InputError) and isinstance(e.value, TypeError)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("call, says", [
    (lambda: api.convert([]), "no log given"),
    (lambda: api.simulate(TRUTH, PRBS, noise=True, seed=-1), "seed -1"),
])
def test_an_unusable_value_is_one_line(call, says):
    with pytest.raises(InputError, match=says) as e:
        call()
    assert "\n" not in str(e.value)


def test_a_mistyped_fit_keyword_is_an_input_error_too():
    with pytest.raises(InputError, match="'t_start'"):
        api.fit("tf", PRBS, t_start="a")


@pytest.mark.parametrize("call, says", [
    (lambda out: api.batch([LAB / "none.toml"], out=out, jobs=0), "'jobs' = 0: 1 to 256"),
    (lambda out: api.batch([LAB / "none.toml"], out=out, jobs="2"),
     "'jobs' must be an int, not str"),
    (lambda out: api.batch([LAB / "none.toml"], out=out, drift_sigma=float("nan")),
     "'drift_sigma' = nan: a positive, finite"),
    (lambda out: api.batch([LAB / "none.toml"], out=out, drift_sigma=0.0),
     "'drift_sigma' = 0.0: a positive, finite"),
    (lambda out: api.convert([PRBS], resample="0.1"), "'resample' must be a float, not str"),
    (lambda out: api.convert([PRBS], set=["a=1"]), "'set' must be a Mapping, not list"),
    (lambda out: api.report([TRUTH], out / "r.pdf", title=5), "'title' must be a str, not int"),
    (lambda out: api.report([], out / "r.pdf"), "'files' = \\[\\]: give at least one"),
])
def test_keywords_the_command_line_refuses_are_argument_errors_before_any_work(call, says,
                                                                               tmp_path):
    """batch(jobs=0) ran although --jobs refuses 0; jobs='2', convert(resample='0.1'),
    set=['a=1'], report(title=5) raised Python's raw TypeError or ValueError; report([]) wrote a
    PDF of nothing: each is an ArgumentError naming the keyword, and nothing is written."""
    out = tmp_path / "out"
    with pytest.raises(ArgumentError, match=says) as e:
        call(out)
    assert "\n" not in str(e.value)
    assert not out.exists() and not (out / "r.pdf").exists()


def test_convert_run_is_checked_and_batch_takes_a_client():
    """api.convert(run=3) is an ArgumentError before any work; api.batch takes a scheduler
    object (a dask Client: anything with submit) as well as an address."""
    from heli_id import api
    from heli_id.errors import ArgumentError

    with pytest.raises(ArgumentError, match="'run' must be a str"):
        api.convert(["x.h5"], run=3)

    class Client:                               # what the batch asks of a scheduler object
        def submit(self, *a, **k):
            raise RuntimeError("submitted")

    with pytest.raises(ArgumentError, match="'scheduler' must be a str"):
        api.batch(["m.toml"], scheduler=5)
    try:
        api.batch(["/nonexistent/m.toml"], scheduler=Client())
    except ArgumentError as e:                  # the object itself is not refused
        pytest.fail(str(e))
    except Exception:
        pass
