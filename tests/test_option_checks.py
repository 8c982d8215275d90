"""Options and files refused in one line at the edge (exit 1, nothing written): motor lag
orders in a rig file, a setpoint of ``sampling``, covariance matrices, a PRBS clock, the rig id
of a generated twin rotor, ``convert --resample``, the validation window options, ``fit
arx``'s and ``fit frf``'s options, a grey-box model file's bounds."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from heli_id.cli import cli
from heli_id.errors import ArgumentError, InputError

from conftest import ROOT, write

CE150 = ROOT / "datasets" / "ce150-a"
QUANSER = ROOT / "datasets" / "quanser-a"


def refused(res, *words, written=()):
    """Exit 1, one line on stderr holding every word, no traceback, nothing written."""
    assert res.exit_code == 1, (res.exit_code, res.output, res.stderr)
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    for p in written:
        assert not os.path.exists(p), p
    return err


def with_value(text: str, table: str, value: str) -> str:
    """A TOML text with the ``value = …`` of ``[table]`` replaced (one line or several)."""
    i = text.index(f"[{table}]")
    j = text.index("value", i)
    k = text.index("\n[", j) if text[j:].startswith("value = [\n") else text.index("\n", j)
    end = text.index("\n", k + 1) if text[j:].startswith("value = [\n") else k
    return text[:j] + f"value = {value}" + text[end:]


# ---------------------------------------------------------------- 1. motor lag orders
@pytest.mark.parametrize("order", ["2.7", "2.4", "1e9"])
def test_a_fractional_motor_lag_order_is_refused_on_reading(runner, tmp_path, order):
    from heli_id import api

    rig = write(tmp_path / "rig.toml",
                with_value((CE150 / "truth.toml").read_text(), "parameters.n1", order))
    out = tmp_path / "out.csv"
    for args in (["validate", rig, str(CE150 / "arx_prbs.csv")], ["sampling", rig],
                 ["model", "linearize", rig],
                 ["simulate", rig, str(CE150 / "arx_prbs.csv"), "-o", str(out)]):
        refused(runner.invoke(cli, args), rig, "n1", "1, 2", written=[out])
    with pytest.raises(InputError, match=r"rig\.toml: \[parameters\.n1\].*whole number"):
        api.load(rig)


# ---------------------------------------------------------------- 2. setpoints
@pytest.mark.parametrize("args", [["--elev", "nan"], ["--u1", "nan"], ["--elev", "100"]])
def test_sampling_refuses_the_setpoint_linearize_refuses(runner, args):
    rig = str(CE150 / "truth.toml")
    err = refused(runner.invoke(cli, ["sampling", rig] + args), args[0], "a setpoint")
    assert refused(runner.invoke(cli, ["model", "linearize", rig] + args)) == err


def test_api_sampling_refuses_a_setpoint_that_is_no_number():
    from heli_id import api

    with pytest.raises(InputError, match="--elev '0.5': a setpoint elev is a number"):
        api.sampling(CE150 / "truth.toml", elev="0.5")


# ---------------------------------------------------------------- 3. covariances
def _identity_text(sign: float = 1.0, off: float = 0.0) -> str:
    rows = [[sign * (i == j) + (off if (i, j) == (0, 1) else 0.0) for j in range(5)]
            for i in range(5)]
    return "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in rows) + "]"


R_D = '''[heli_id]
schema = 1

[rig]
id = "quanser-a"
kind = "quanser"

[matrices.R_d]
value = {value}
unit = "rad^2, (rad/s)^2"
'''


@pytest.mark.parametrize("value,what", [(_identity_text(-1.0), "not positive semi-definite"),
                                        (_identity_text(1.0, 0.3), "not symmetric")])
def test_kalman_tune_refuses_a_covariance_that_is_none(runner, tmp_path, value, what):
    bad = write(tmp_path / "imu.toml", R_D.format(value=value))
    out = tmp_path / "k.toml"
    refused(runner.invoke(cli, ["fit", "kalman-tune", str(QUANSER / "flight.csv"), "--params",
                                str(QUANSER / "truth.toml"), "--params", bad, "-o", str(out)]),
            bad, "[matrices.R_d]", what, written=[out, tmp_path / "k.pdf"])


def test_a_symmetric_positive_definite_covariance_is_read():
    from heli_id.io.params import params_from_doc
    import tomllib

    ps = params_from_doc(tomllib.loads(R_D.format(value=_identity_text(2.0))), "imu.toml")
    assert np.allclose(ps.matrices["R_d"]["value"], 2 * np.eye(5))
    doc = tomllib.loads(R_D.format(value=_identity_text(1.0)).replace("R_d", "Q_d"))
    doc["matrices"]["Q_d"]["value"] = [[1.0, 0.0], [0.0, -0.5]]
    with pytest.raises(InputError, match=r"imu\.toml: \[matrices\.Q_d\]: not positive"):
        params_from_doc(doc, "imu.toml")


# ---------------------------------------------------------------- 4. a PRBS clock
def test_prbs_clock_of_a_fraction_of_samples_refused(runner, tmp_path):
    out = tmp_path / "p.csv"
    base = ["excite", "prbs", "--amplitude", "0.2", "--duration", "10", "--dt", "0.01",
            "-o", str(out)]
    refused(runner.invoke(cli, base + ["--clock", "0.015"]), "--clock 0.015 s",
            "whole number of samples of 0.01 s", written=[out])
    res = runner.invoke(cli, base + ["--clock", "0.03"])
    assert res.exit_code == 0, res.output
    lines = out.read_text().splitlines()
    assert "# clock: 0.03" in lines
    u = np.array([float(ln.split(",")[1]) for ln in lines if ln[:1].isdigit()])
    runs = np.diff(np.flatnonzero(np.r_[True, np.diff(u) != 0, True]))
    assert np.all(runs[:-1] % 3 == 0), runs[:10]        # every bit 3 samples (0.03 s)


# ---------------------------------------------------------------- 5. a generated twin rotor
def test_generated_twin_rotor_files_share_one_rig_id_and_chain(runner, tmp_path):
    gen, t = tmp_path / "tr", tmp_path / "t"
    t.mkdir()
    res = runner.invoke(cli, ["datasets", "generate", "--rig", "twin-rotor", "--seed", "5",
                              "--out", str(gen)])
    assert res.exit_code == 0, res.output
    ids = {p.name: re.search(r"^# rig: (.*)$", p.read_text(), re.M).group(1)
           for p in gen.glob("*.csv")}
    assert set(ids.values()) == {"twin-rotor-seed5"}, ids
    chain = [["center-of-mass", "center_of_mass.csv", None, "com"],
             ["pendulum-inertia", "pendulum_1.csv pendulum_2.csv", "com", "pend"],
             ["principal-inertia", "principal_inertia.csv", "pend", "pi"],
             ["thrust-curve", "thrust_pwm.csv --direction duty", "pi", "thrust"]]
    for name, data, upstream, out in chain:
        args = ["fit", name] + [str(gen / a) if a.endswith(".csv") else a
                                for a in data.split()]
        args += ["--params", str(t / f"{upstream}.toml")] if upstream else []
        res = runner.invoke(cli, args + ["-o", str(t / f"{out}.toml"), "--no-report"])
        assert res.exit_code == 0, (name, res.output, res.stderr)


# ---------------------------------------------------------------- 6. convert --resample
def test_convert_refuses_a_resampling_far_finer_than_the_logs(runner, tmp_path):
    from heli_id import api

    t = np.arange(101) * 0.01
    a = write(tmp_path / "a.csv", "t,u1\n" + "\n".join(f"{x:.2f},{np.sin(x):.6f}" for x in t))
    b = write(tmp_path / "b.csv", "t,y_elev\n" + "\n".join(f"{x:.2f},{np.cos(x):.6f}"
                                                          for x in t))
    out = tmp_path / "x.csv"
    for ts in ("1e-7", "1e-5"):
        refused(runner.invoke(cli, ["convert", a, b, "--resample", ts, "-o", str(out)]),
                f"--resample {float(ts):g} s", "more than 10× the 101", written=[out])
    with pytest.raises(InputError, match="more than 10×"):
        api.convert([a, b], resample=1e-7)
    res = runner.invoke(cli, ["convert", a, b, "--resample", "0.001", "-o", str(out)])
    assert res.exit_code == 0, res.output                    # 10× finer: allowed
    assert "1001 samples" in res.output


@pytest.mark.parametrize("ts", ["inf", "nan", "0", "-0.01", "-inf", "1e308"])
def test_convert_names_a_resample_that_is_no_sample_time(runner, tmp_path, ts):
    """Not 'the logs share no stretch of time' (they share 1 s): the option and a valid value."""
    from heli_id import api

    t = np.arange(101) * 0.01
    a = write(tmp_path / "a.csv", "t,u1\n" + "\n".join(f"{x:.2f},{np.sin(x):.6f}" for x in t))
    b = write(tmp_path / "b.csv", "t,y_elev\n" + "\n".join(f"{x:.2f},{np.cos(x):.6f}"
                                                          for x in t))
    out = tmp_path / "x.csv"
    err = refused(runner.invoke(cli, ["convert", a, b, f"--resample={ts}", "-o", str(out)]),
                  f"--resample {float(ts):g}", "finite sample time in seconds, > 0",
                  written=[out])
    assert "share no stretch" not in err, err
    with pytest.raises(InputError, match="finite sample time in seconds"):
        api.convert([a, b], resample=float(ts))
    with pytest.raises(ArgumentError, match="'resample' must be a float, not str"):
        api.convert([a, b], resample="x")        # a keyword of the wrong type, before any work


# ---------------------------------------------------------------- 7. small option checks
def _fit(runner, tmp_path, *args):
    out = tmp_path / "o.toml"
    return runner.invoke(cli, ["fit", *args, "-o", str(out), "--no-report"]), out


@pytest.mark.parametrize("kind", ["tf", "arx", "greybox"])
def test_validation_window_options_named_and_needing_validate(runner, tmp_path, kind):
    data, val = str(CE150 / "arx_prbs.csv"), str(CE150 / "arx_prbs_validation.csv")
    extra = ["--model", "ce150"] if kind == "greybox" else []
    res, out = _fit(runner, tmp_path, kind, data, *extra, "--validate", val,
                    "--validate-t-start", "30", "--validate-t-end", "20")
    refused(res, "--validate-t-start 30 s is not before --validate-t-end 20 s", written=[out])
    res, out = _fit(runner, tmp_path, kind, data, *extra, "--validate-t-start", "30")
    refused(res, "--validate-t-start without --validate", written=[out])


def test_validation_window_past_the_record_names_the_validate_options():
    from heli_id.kinds.validating import validation_inputs
    from heli_id.io.load import load_records

    recs = load_records(str(CE150 / "arx_prbs_validation.csv"))
    with pytest.raises(InputError, match="no samples with --validate-t-start 3000 s"):
        validation_inputs({"validate": recs, "validate_t_start": 3000.0, "t_start": 1.0})


@pytest.mark.parametrize("args,words", [
    (["--decimate", "-3"], ["--decimate '-3'", "whole number ≥ 1"]),
    (["--decimate", "0"], ["--decimate '0'", "whole number ≥ 1"]),
    (["--decimate", "2.5"], ["--decimate '2.5'", "whole number ≥ 1"]),
    (["--detrend", "prefix", "--prefix", "-1"], ["--prefix -1 s", "positive"]),
    (["--nb", "0"], ["--nb '0'", "from 1", "input term"]),
    (["--nb", "0:2"], ["--nb '0:2'", "from 1"]),
])
def test_arx_options_refused(runner, tmp_path, args, words):
    res, out = _fit(runner, tmp_path, "arx", str(CE150 / "arx_prbs.csv"), *args)
    refused(res, *words, written=[out])


@pytest.mark.parametrize("args", [["--input", "u1", "--input", "y_azim"],
                                  ["--input", "u1,y_azim"]])
def test_frf_refuses_a_second_input(runner, tmp_path, args):
    out = tmp_path / "f.csv"
    res = runner.invoke(cli, ["fit", "frf", str(CE150 / "arx_prbs.csv"), *args, "--output",
                              "y_elev", "-o", str(out)])
    refused(res, "--input u1,y_azim", "one input per estimate", written=[out])


GREYBOX = '''
STATES = ["x"]
INPUTS = ["u1"]
OUTPUTS = ["x"]
PARAMETERS = {"a": {"value": 0.0, "lower": 1.0, "upper": 0.5, "unit": "1/s"}}

def ode(x, u, p):
    return -p["a"] * x[0] + u[0]
'''


def test_greybox_bounds_lower_above_upper(tmp_path):
    from heli_id.models.modelfile import load_model

    path = write(tmp_path / "m.py", GREYBOX)
    with pytest.raises(InputError) as e:
        load_model(path)
    assert str(e.value) == (f"{path}: parameter 'a': lower 1 is above upper 0.5: the bounds "
                            "are [lower, upper]")
    with pytest.raises(InputError, match="bounds \\[nan, 0.5\\] are not numbers"):
        load_model(write(tmp_path / "n.py", GREYBOX.replace('"lower": 1.0', '"lower": '
                                                             'float("nan")')))
    assert Path(path).exists()


# ------------------------------------------------- 11. rig experiments' numeric options
@pytest.mark.parametrize("window,words", [("0", ["'window' = 0.0", "positive"]),
                                          ("-1", ["'window' = -1.0", "positive"]),
                                          ("0.001", ["0.001 s is 0 samples", "at least 5",
                                                     "0.05 s"]),
                                          ("0.04", ["0.04 s is 4 samples", "at least 5"])])
def test_gyro_gain_refuses_a_window_below_the_differentiators_five_samples(runner, tmp_path,
                                                                           window, words):
    """--window 0, -1, 0.001 were replaced by 5 samples and fitted (exit 0): a window that is
    not positive, or shorter than the cubic Savitzky-Golay differentiator's 5 samples, is
    refused; 0.05 s (5 samples at 100 Hz) is taken."""
    out = tmp_path / "g.toml"
    base = ["fit", "gyro-gain", str(CE150 / "gyro.csv"), "--params", str(CE150 / "truth.toml"),
            "-o", str(out), "--no-report"]
    refused(runner.invoke(cli, base + ["--window", window]), *words, written=[out])
    res = runner.invoke(cli, base + ["--window", "0.05"])
    assert res.exit_code == 0 and out.exists(), res.output


@pytest.mark.parametrize("value", ["0", "-5", "1"])
def test_motor_static_refuses_fewer_than_two_settled_samples(runner, tmp_path, value):
    """--min-samples 0 or -5 (and min_samples = -4 in a manifest, the API's keyword) were
    taken: a level's standard error needs at least 2 settled samples."""
    from heli_id import api

    out = tmp_path / "m.toml"
    refused(runner.invoke(cli, ["fit", "motor-static", str(CE150 / "motor_static.csv"),
                                "--params", str(CE150 / "truth.toml"), "--min-samples", value,
                                "-o", str(out), "--no-report"]),
            f"'min_samples' = {value}", "at least 2", written=[out])
    with pytest.raises(InputError, match="at least 2"):
        api.fit("motor-static", CE150 / "motor_static.csv", params=CE150 / "truth.toml",
                min_samples=int(value))


@pytest.mark.parametrize("sigma", ["0", "-1", "nan", "inf"])
def test_batch_refuses_a_drift_threshold_that_is_not_positive_and_finite(runner, tmp_path,
                                                                         sigma):
    """--drift-sigma -1, 0, nan, inf were taken (every parameter 'drifted at 0.0 sigma')."""
    out = tmp_path / "b"
    refused(runner.invoke(cli, ["batch", str(ROOT / "experiments" / "ce150-a.toml"), "--out",
                                str(out), "--drift-sigma", sigma]),
            f"--drift-sigma {float(sigma)}", "positive, finite", written=[out])


@pytest.mark.parametrize("init,words", [
    ("I_elev=-1", ["--init I_elev=-1: I_elev is positive", "> 0 kg*m^2"]),
    ("I_elev=0", ["--init I_elev=0: I_elev is positive"]),
    ("B_elev=-1", ["--init B_elev=-1: B_elev is at least 1e-08 N*m*s in this fit"])])
def test_an_init_outside_a_parameters_bound_is_refused_before_fitting(runner, tmp_path, init,
                                                                      words):
    """--init I_elev=-1 printed numpy's overflow warnings and 'did not converge (diverged)';
    I_elev=0 a message for model-file authors ('ode gives -inf … ca.sqrt'): a start outside
    the parameter's sign or the fit's bound is refused in one line, before any fitting."""
    out = tmp_path / "b.toml"
    refused(runner.invoke(cli, ["fit", "body-dynamics", str(CE150 / "body_dynamics_06.csv"),
                                "--params", str(CE150 / "truth.toml"), "--init", init,
                                "-o", str(out), "--no-report"]), *words, written=[out])


def test_a_figure_format_without_figures_is_refused(runner, tmp_path):
    """--format png without --figures was silently ignored (the report is a PDF anyway)."""
    out = tmp_path / "c.toml"
    refused(runner.invoke(cli, ["fit", "sensor-calibration", str(CE150 / "calibration.csv"),
                                "--format", "png", "-o", str(out)]),
            "--format png", "--figures DIR", written=[out, tmp_path / "c.pdf"])
    res = runner.invoke(cli, ["fit", "sensor-calibration", str(CE150 / "calibration.csv"),
                              "--format", "png", "--figures", str(tmp_path / "figs"), "-o",
                              str(out), "--no-report"])
    assert res.exit_code == 0 and any(p.suffix == ".png" for p in (tmp_path / "figs").iterdir())


def test_gyro_gains_default_window_is_widened_on_a_coarse_record(runner, tmp_path):
    """The default 0.31 s is 4 samples of a record sampled every 0.08 s: it is widened to the
    differentiator's 5 samples and said (a given --window that short is refused, above); the
    fit holds the virtual rig's truth within 4 standard errors and 1 %."""
    import json

    from heli_id.io.csv import write_csv
    from heli_id.io.load import load_records
    from heli_id.io.params import read_params

    (r,) = load_records(str(CE150 / "gyro.csv"))
    write_csv(tmp_path / "g8.csv", {f"{k} [{r.unit(k)}]" if r.unit(k) not in ("", "1") else k:
                                    r.columns[k][::8] for k in r.columns})
    res = runner.invoke(cli, ["fit", "gyro-gain", str(tmp_path / "g8.csv"), "--params",
                              str(CE150 / "truth.toml"), "--no-report", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert any("widened to 5 samples" in n for n in doc["notes"]), doc["notes"]
    k, se = doc["parameters"]["K_gyro"]["value"], doc["parameters"]["K_gyro"]["stderr"]
    truth = read_params(CE150 / "truth.toml").value("K_gyro")
    assert abs(k - truth) < 4 * se and abs(k - truth) < 0.01 * truth, (k, se, truth)
