"""Reports a TA would grade: values rounded to their standard errors (the files keep full
precision), not-significant values labelled and warned about, diagnostics blocks headed once,
no absolute paths in titles, wide tables split rather than wrapped, pole-zero maps in × and ○,
comparison panels on an honest shared axis."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from heli_id.experiments.base import ExperimentResult, significance_warnings
from heli_id.io.params import Parameter
from heli_id.report.appendix import diagnostics_sections
from heli_id.report.document import (Document, no_parameters_text,
                                     parameter_rows, rounded, short_paths, titled, value_text)
from heli_id.report.figures import Figure, Series, Table

# a Python list or dict as printed: ['a', …], [0.1, …], {'k': …}
REPR = re.compile(r"\[\s*['\"]|\{\s*['\"]|\[\s*[-+]?\d[\d.e+-]*\s*,")


@pytest.mark.parametrize("v, s, text", [
    (-3.2e-6, 9.5e-6, "(−3.2 ± 9.5)e-06"),
    (0.0002, 0.0016, "0.0002 ± 0.0016"),
    (0.03683193, 0.00186579, "0.0368 ± 0.0019"),
    (27.118759, 1.37375, "27.1 ± 1.4"),
    (-0.0220663, 0.00112, "−0.0221 ± 0.0011"),
    (0.996, 0.0996, "1.00 ± 0.10"),              # 0.0996 rounds up to 0.10: one digit fewer
    (123456.0, 789.0, "(1.2346 ± 0.0079)e+05"),
    (5.0, 0.0, "5"), (5.0, None, "5"), (5.0, float("inf"), "5"),
])
def test_values_are_rounded_to_two_digits_of_their_error(v, s, text):
    assert rounded(v, s) == text


def test_not_significant_is_labelled_and_warned():
    ct = Parameter(0.0002, "1", 0.0016, "greybox")
    ok = Parameter(0.96, "1", 0.0017, "greybox")
    held = Parameter(0.0, "1", 0.5, "greybox (fixed)")
    assert value_text(ct) == "0.0002 ± 0.0016 (not significant)"
    assert value_text(ok) == "0.9600 ± 0.0017"
    assert "not significant" not in value_text(held)
    rows = parameter_rows({"ct": ct, "bt": ok})
    assert "not significant" in rows[1] and "not significant" not in rows[2]
    assert "0.0002 ± 0.0016" in rows[1] and "8e+02 %" in rows[1]
    r = ExperimentResult(experiment="greybox", parameters={"ct": ct, "bt": ok, "x": held})
    w = significance_warnings(r)
    assert w == ["ct = 0.0002 ± 0.0016 (not significant): its standard error exceeds its "
                 "value, so the data do not determine it, nor its sign"]


def test_terminal_and_files_precision(runner, tmp_path):
    """The terminal rounds to the error; the parameter file keeps every digit."""
    from heli_id.cli import cli
    from heli_id.io.params import read_params
    from heli_id.io.csv import write_csv

    from test_tf import zoh_record

    t, u, y = zoh_record(seed=1)
    f = tmp_path / "r.csv"
    write_csv(f, {"t": t, "u1": u, "y_elev": y})
    out = tmp_path / "p.toml"
    res = runner.invoke(cli, ["fit", "tf", str(f), "--poles", "2", "--zeros", "1",
                              "--no-report", "-o", str(out)])
    assert res.exit_code == 0, res.output
    p = read_params(out).parameters["den_2"]
    line = next(ln for ln in res.output.splitlines() if ln.strip().startswith("den_2 ="))
    assert line.split("=", 1)[1].strip() == f"{rounded(p.value, p.stderr, '-')} 1/s^2"
    m = re.search(r"= (\S+) ± (\S+) ", line)
    assert len(m.group(2).replace(".", "").lstrip("0")) == 2          # two digits of error
    assert len(m.group(1).split(".")[1]) == len(m.group(2).split(".")[1])
    assert p.value != float(m.group(1))                                 # the file: all digits


def test_diagnostic_blocks_are_headed_once_as_tables():
    d = {"fit_percent": 85.0, "outputs": {"pitch": {"a": 1.0, "b": [2.0, 3.0], "sub": {"c": 3.0}},
                                          "yaw": {"a": 4.0}},
         "orders": [{"n": 2, "fit": [60.0]}, {"n": 3, "fit": [70.5]}]}
    secs = diagnostics_sections(d)
    heads = [h for h, _ in secs]
    assert heads == ["Diagnostics", "Diagnostics: orders", "Diagnostics — outputs — pitch",
                     "Diagnostics — outputs — yaw"]
    lines = dict(secs)
    assert [ln.split() for ln in lines["Diagnostics: orders"]] == [["#", "n", "fit"],
                                                                   ["1", "2", "60"],
                                                                   ["2", "3", "70.5"]]
    assert lines["Diagnostics — outputs — pitch"][1].split() == ["b", "2,", "3"]
    assert not any(REPR.search(ln) for _, body in secs for ln in body)


def test_no_absolute_paths_in_titles():
    doc = Document("heli-id validate — /home/ta/logs/run 3/flight.csv",
                   figures=[Figure("f", "t [s]", "y [rad]",
                                   [Series([0], [0], "/data/lab/x.csv: measured")],
                                   caption="/data/lab/x.csv: measured and simulated (fit 80 %)")],
                   tables=[Table("logs", ["log", "Vs [V]"], [["/data/lab/1_Elev_5.csv", 10.0]])])
    t = titled(doc)
    assert t.figures[0].caption == "x.csv: measured and simulated (fit 80 %)"
    assert t.figures[0].series[0].label == "x.csv: measured"
    assert t.tables[0].rows[0][0] == "1_Elev_5.csv"
    assert "/" not in t.title.replace("run 3/", "")
    for keep in ("Im s [rad/s]", "K_f [N/V]", "3/4 of the record", "MU/(rad/s)"):
        assert short_paths(keep) == keep


def test_wide_tables_are_split_not_wrapped():
    from heli_id.report.pdf import table_blocks

    t = Table("logs", ["log"] + [f"a very long column header {i}" for i in range(6)],
              [["1_Elev_5.csv"] + [1.0] * 6, ["1_Elev_6.csv"] + [2.0] * 6])
    blocks = table_blocks([t])
    assert len(blocks) > 1 and blocks[1][0] == "logs (continued)"
    for _, lines in blocks:
        assert all(len(ln) <= 100 for ln in lines)
        assert lines[1].startswith("1_Elev_5.csv") and lines[2].startswith("1_Elev_6.csv")
    shown = " ".join(blocks[0][1][0] + b[1][0] for b in blocks)
    assert all(f"header {i}" in shown for i in range(6))


def test_empty_parameter_table_says_why():
    r = ExperimentResult(experiment="kalman-tune", parameters={}, matrices={"Q_d": {}, "R_d": {}})
    assert no_parameters_text(r).startswith("none: kalman-tune gives matrices (Q_d, R_d)")
    assert "identifies no parameters" in no_parameters_text(ExperimentResult(experiment="x", parameters={}))


def test_pole_zero_map_marks_poles_and_zeros(tmp_path):
    from heli_id.report.figures import pole_zero_figure
    from heli_id.report.pdf import draw
    from heli_id.report.style import matplotlib

    fig = pole_zero_figure("pz", [-1 + 2j, -1 - 2j], [-3.0])
    _, plt = matplotlib()
    f, ax = plt.subplots()
    draw(ax, fig)
    markers = {ln.get_label(): ln.get_marker() for ln in ax.get_lines()
               if not ln.get_label().startswith("_")}
    axis = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_label().startswith("_")]
    plt.close(f)
    assert markers == {"poles": "x", "zeros": "o"}
    assert axis == [0.0]                             # the imaginary axis drawn


def test_two_rig_panels_share_an_honest_axis():
    from heli_id.report.compare import difference_text, panel_limits

    vals = [("rig-a", 1.00, 0.001), ("rig-b", 1.01, 0.001)]
    lo, hi = panel_limits(vals)
    assert hi - lo >= 0.2 * 1.01                      # a 1 % difference stays small
    assert lo < 1.00 - 0.002 and hi > 1.01 + 0.002    # both error bars inside
    assert difference_text(vals) == "+1.0 %, z = 7.1"
    wide = [("rig-a", 1.0, 0.5), ("rig-b", 3.0, 0.5)]
    lo, hi = panel_limits(wide)
    assert lo <= 0.0 and hi >= 4.0
    assert panel_limits([("a", 1.0, float("inf")), ("b", float("nan"), 0.1)]) is not None
    assert np.isfinite(panel_limits([("a", 0.0, 0.0)])[0])


# ------------------------------------------------------------------ page 1 (issue 34)
def _pages(path) -> list[str]:
    from pypdf import PdfReader

    return [p.extract_text() for p in PdfReader(str(path)).pages]


def _no_repr(pages: list[str]) -> None:
    bad = [ln for t in pages for ln in t.splitlines() if REPR.search(ln)]
    assert not bad, bad[:5]


def _fit_cells(page: str, name: str) -> list[str]:
    """The fit % cells of the fit table's rows of one record (by file name)."""
    lines = page.split("as MATLAB compare defines it)", 1)[1].splitlines()
    head = next(re.split(r"\s{2,}", ln.strip()) for ln in lines if ln.startswith("record"))
    k = head.index("fit [%]")
    rows = [re.split(r"\s{2,}", ln.strip()) for ln in lines if ln.split() and
            ln.split()[0] == name]
    return [r[k] for r in rows]


def test_page_one_of_a_tf_fit_holds_the_model_and_every_validation_record(runner, tmp_path):
    """A tf fit validated on another record and on another window of its own: page 1 writes
    the transfer function, lists every record with its fit % as --json has it (to the
    printed digits) and no page holds a Python list or dict."""
    from heli_id.cli import cli
    from heli_id.io.csv import write_csv
    from test_tf import zoh_record

    files = []
    for seed in (1, 2):
        t, u, y = zoh_record(seed=seed)
        files.append(tmp_path / f"rec{seed}.csv")
        write_csv(files[-1], {"t": t, "u1": u, "y_elev": y})
    args = ["fit", "tf", str(files[0]), "--poles", "2", "--zeros", "1", "--t-end", "20",
            "--validate", str(files[1]), "--validate", str(files[0]),
            "--validate-t-start", "20"]
    res = runner.invoke(cli, args + ["--report", str(tmp_path / "tf.pdf")])
    assert res.exit_code == 0, res.output
    assert "y_elev(s)/u1(s) = ──" in res.output           # the terminal writes it too
    doc = json.loads(runner.invoke(cli, args + ["--no-report", "--json"]).stdout)
    pages = _pages(tmp_path / "tf.pdf")
    one = pages[0]
    assert "Transfer function" in one and "y_elev(s)/u1(s) = ──" in one
    assert "s² + (" in one and "poles of y_elev/u1" in one
    val = doc["diagnostics"]["validation"]
    assert len(val) == 2 and doc["diagnostics"]["validation_fit_percent"] == val[0]["fit_percent"]
    got = _fit_cells(one, "rec2.csv") + _fit_cells(one, "rec1.csv")
    want = [f"{val[0]['fit_percent']:.2f}", f"{doc['diagnostics']['fit_percent']:.2f}",
            f"{val[1]['fit_percent']:.2f}"]
    assert got == want
    assert "Residual tests" in one and any("appendix" in t for t in pages[-2:])
    assert "Diagnostics" not in one
    _no_repr(pages)


def test_validate_of_an_ss_file_names_only_its_own_options(runner, tmp_path):
    """`validate` of an ss parameter file: page 1 lists the record with its fit % as --json
    has it; its carry-over advice names validate's options (--t-start, --x0), never fit's
    --validate-*."""
    from heli_id.cli import cli
    from heli_id.io.csv import write_csv
    from test_tf import zoh_record

    t, u, y = zoh_record(seed=3)
    write_csv(tmp_path / "est.csv", {"t": t, "u1": u, "y_elev": y})
    t, u, y = zoh_record(seed=4, den=[1.0, 0.3, 9.0])        # another plant: no carry-over
    write_csv(tmp_path / "other.csv", {"t": t, "u1": u, "y_elev": y})
    res = runner.invoke(cli, ["fit", "ss", str(tmp_path / "est.csv"), "--input", "u1",
                              "--output", "y_elev", "--order", "2", "--no-report",
                              "-o", str(tmp_path / "ss.toml")])
    assert res.exit_code == 0, res.output
    args = ["validate", str(tmp_path / "ss.toml"), str(tmp_path / "other.csv")]
    res = runner.invoke(cli, args + ["--report", str(tmp_path / "v.pdf")])
    assert res.exit_code == 0, res.output
    assert "does not carry over" in res.stderr
    assert "--validate" not in res.stderr and "--t-start" in res.stderr
    doc = json.loads(runner.invoke(cli, args + ["--json"]).stdout)
    pages = _pages(tmp_path / "v.pdf")
    assert _fit_cells(pages[0], "other.csv") == \
        [f"{doc['diagnostics']['validation'][0]['fit_percent']:.2f}"]
    row = next(ln for ln in pages[0].splitlines() if ln.startswith("other.csv"))
    assert row.split()[-1] == "yes"                                  # carry-over fired
    assert "--validate" not in "".join(pages)
    _no_repr(pages)


def test_lab_report_composes_parameter_files_with_contents(runner, tmp_path):
    """`heli-id report A.toml B.toml -o LAB.pdf`: a contents page naming each part and its
    first page, where that part's page 1 (its model) is."""
    from heli_id.cli import cli

    a = tmp_path / "cal.toml"
    res = runner.invoke(cli, ["fit", "sensor-calibration", "datasets/ce150-a/calibration.csv",
                              "--no-report", "-o", str(a)])
    assert res.exit_code == 0, res.output
    b = tmp_path / "grav.toml"
    res = runner.invoke(cli, ["fit", "gravity-torque", "datasets/ce150-a/gravity_torque.csv",
                              "--params", str(a), "--no-report", "-o", str(b)])
    assert res.exit_code == 0, res.output
    out = tmp_path / "lab.pdf"
    res = runner.invoke(cli, ["report", str(a), str(b), "-o", str(out)])
    assert res.exit_code == 0, res.output
    pages = _pages(out)
    listed = {ln.split()[1]: int(ln.split()[2]) for ln in pages[0].split("Contents", 1)[1]
              .splitlines() if len(ln.split()) == 3 and ln.split()[2].isdigit()}
    assert list(listed) == ["sensor-calibration", "gravity-torque"]
    assert "k_elev" in pages[listed["sensor-calibration"] - 1]
    assert "tau_g" in pages[listed["gravity-torque"] - 1]
    assert all(f"page {k} of {len(pages)}" in t for k, t in enumerate(pages, 1))
    _no_repr(pages)
    res = runner.invoke(cli, ["report", str(a), "-o", str(a)])       # never over an input
    assert res.exit_code == 1 and not (tmp_path / "lab2.pdf").exists()


REAL = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "real")


@pytest.mark.skipif(not os.path.isdir(os.path.join(REAL, "heli2dof-lab")),
                    reason="../shared/real is absent")
def test_real_pitch_log_page_one(runner, tmp_path):
    """The 2-DOF lab's pitch log, validated on the yaw log and on the rest of its own record."""
    from heli_id.cli import cli

    d = os.path.join(REAL, "heli2dof-lab")
    args = ["fit", "tf", os.path.join(d, "pitch_may19_1.csv"), "--input", "v_pitch",
            "--output", "pitch", "--poles", "2", "--zeros", "1", "--t-end", "12.06",
            "--validate", os.path.join(d, "yaw_may19_1.csv"), "--validate",
            os.path.join(d, "pitch_may19_1.csv"), "--validate-t-start", "12.06"]
    res = runner.invoke(cli, args + ["--report", str(tmp_path / "p.pdf"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    pages = _pages(tmp_path / "p.pdf")
    assert "pitch(s)/v_pitch(s) = ──" in pages[0]
    val = doc["diagnostics"]["validation"]
    assert _fit_cells(pages[0], "yaw_may19_1.csv") == [f"{val[0]['fit_percent']:.2f}"]
    assert _fit_cells(pages[0], "pitch_may19_1.csv")[1:] == [f"{val[1]['fit_percent']:.2f}"]
    _no_repr(pages)


def test_tanks_model_file_page_one_and_its_cost_slices(runner, tmp_path):
    """The cascaded tanks of a user's model file (k1 nearly collinear with the others): page 1
    lists the grey-box parameters with units and the validation record with --json's fit %;
    every parameter's cost slice shows both sides of its parabola."""
    import numpy as np

    from heli_id import api
    from heli_id.cli import cli
    from heli_id.io.csv import write_csv
    from test_validation_fits import TANK, tank_record

    model = tmp_path / "tanks.py"
    model.write_text(TANK)
    for name, seed in (("est", 1), ("val", 2)):
        write_csv(tmp_path / f"{name}.csv", tank_record(seed))
    args = ["fit", "greybox", str(tmp_path / "est.csv"), "--model", str(model),
            "--validate", str(tmp_path / "val.csv"), "--validate-x0", "fit"]
    res = runner.invoke(cli, args + ["--report", str(tmp_path / "t.pdf"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    pages = _pages(tmp_path / "t.pdf")
    assert "Grey-box model" in pages[0] and "tanks.py" in pages[0]
    assert re.search(r"\nk1 .* V\^0\.5/s", pages[0])
    assert _fit_cells(pages[0], "val.csv") == \
        [f"{doc['diagnostics']['validation'][0]['fit_percent']['y']:.2f}"]
    _no_repr(pages)
    fit = api.fit("greybox", str(tmp_path / "est.csv"), model=str(model))
    figs = fit.figures(draw=False)
    slices = [f for f in figs if f.name.startswith("slice_")]
    assert {f.name for f in slices} == {"slice_k1", "slice_k2", "slice_k3"}
    for f in slices:
        d = np.asarray(f.series[0].y)
        assert d[0] > 4 and d[-1] > 4 and d.min() < 0.5, (f.name, d)     # both sides shown
        assert "slice" in f.caption
    names = [f.name for f in figs if f.name.split("_")[0] in ("slice", "profile")]
    assert names[:2] == ["slice_k1", "profile_k1"]                       # side by side
    prof = next(f for f in figs if f.name == "profile_k1")
    g = np.asarray(prof.series[0].x)
    se = doc["parameters"]["k1"]["stderr"]
    # the profile spans ±3 published errors, far wider than the slice
    assert g[-1] - g[0] == pytest.approx(6 * se, rel=1e-6)
    assert g[-1] - g[0] > 3 * (slices[0].series[0].x[-1] - slices[0].series[0].x[0])


@pytest.mark.skipif(not os.path.isdir(os.path.join(REAL, "quanser-3dof-ctu")),
                    reason="../shared/real is absent")
def test_real_500_hz_greybox_page_one_and_autocorrelation(tmp_path):
    """The CTU lab's 500 Hz Quanser log (LAAS structure, from rest): page 1 holds the nine
    parameters with units and the three fit %; each output's residual autocorrelation is drawn
    past its correlation length."""
    import numpy as np

    from heli_id import api

    fit = api.fit_greybox(os.path.join(REAL, "quanser-3dof-ctu", "meas3b.csv"),
                          model="quanser-laas", x0="zero")
    from heli_id.report.pdf import write_report

    figs = fit.figures(draw=False)                  # the cost slices computed once
    write_report(fit.outcome.document(figs), tmp_path / "g.pdf")
    pages = _pages(tmp_path / "g.pdf")
    for k in ("cl", "bl", "ae1", "ae2", "ce", "be", "at", "ct", "bt"):
        assert re.search(rf"\n{k} .* 1/s", pages[0]), k
    fp = fit.diagnostics["fit_percent"]
    for out in ("travel", "elev", "pitch"):
        row = next(ln for ln in pages[0].splitlines() if f" {out} " in ln and "estimation" in ln)
        assert f"{fp[out]:.2f}" in row
    acs = [f for f in figs if f.name.endswith("_autocorrelation")]
    assert len(acs) == 3
    for f in acs:
        ell = int(re.search(r"correlation length (\d+) samples", f.caption).group(1))
        assert np.asarray(f.series[0].x)[-1] * 500 >= ell > 25
    _no_repr(pages)


def test_dead_time_advice_only_where_the_delay_was_not_estimated():
    """Residuals that follow the input 0.5 s late, past the model's delay: a fit with a fixed
    delay is told to try --delay estimate; one whose delay was estimated is not told again."""
    from types import SimpleNamespace

    import numpy as np

    from heli_id.kinds.tf.experiment import dead_time_hint

    rng = np.random.default_rng(4)
    n, T = 2000, 0.02
    u = rng.standard_normal(n)
    e = np.r_[np.zeros(25), u[:-25]] * 0.5 + 0.1 * rng.standard_normal(n)
    d = SimpleNamespace(y=e, u=u, T=T)
    m = SimpleNamespace(yhat=np.zeros(n), delay=0.1)
    lag, fixed = dead_time_hint(d, m, "y", "u")
    assert lag == pytest.approx(0.5) and "fit with --delay estimate" in fixed
    _, again = dead_time_hint(d, m, "y", "u", estimated=True)
    assert "--delay estimate" not in again and "--poles" in again


def test_fit_table_marks_the_carry_over_per_output_and_says_what_a_fit_is_of():
    """The carry-over column says "yes" only for the outputs the warning names; a table
    whose estimation fit % is of predictions says so per row, and its heading does not call
    it a simulation."""
    from heli_id.report.adapters import _carry_over_said, _of
    from heli_id.report.summary import FitRow, Summary, ModelText, fit_table, page_one
    from heli_id.solvers.validation_records import ValidationRecord, carry_over_warnings

    rec = ValidationRecord(file="val.csv", window=(0.0, 10.0), x0="estimate",
                           fit_percent={"pitch": 52.4, "yaw": 80.1}, rmse={"pitch": 0.07,
                                                                           "yaw": 7.8})
    warns = carry_over_warnings({"pitch": 74.7, "yaw": 89.7}, [rec])
    assert _carry_over_said("val.csv", rec.fit_percent, warns) == {"pitch": True, "yaw": False}
    one = ValidationRecord(file="v1.csv", window=(0.0, 10.0), x0="estimate",
                           fit_percent=-21.0, rmse=0.1)
    said = carry_over_warnings(71.9, [one])
    assert _carry_over_said("v1.csv", {"": -21.0}, said) == {"": True}
    assert _carry_over_said("v1.csv", {"": -21.0}, []) == {"": False}
    rows = [FitRow(record="est.csv", role="estimation", window=None, x0_rule="estimate",
                   fit_percent={"pitch": 99.2}, kind="prediction (one step)"),
            FitRow(record="val.csv", role="validation", window=(0.0, 10.0), x0_rule="estimate",
                   fit_percent={"pitch": 52.4, "yaw": 80.1},
                   carry_over_warning={"pitch": True, "yaw": False})]
    t = fit_table(rows)
    col = t.columns.index("carry-over warning")
    assert [r[col] for r in t.rows] == ["", "yes", "no"]
    assert [r[t.columns.index("fit of")] for r in t.rows] == [
        "prediction (one step)", "simulation", "simulation"]
    heading = page_one(Summary(model=ModelText(heading="m"), fits=rows))[1][0]
    assert "simulation" not in heading and "MATLAB compare" in heading
    # ARX says where its simulation ran; a simulation it stays, as a validation's
    assert _of("simulation on the estimation record") == _of(None) == "simulation"
    rows[0] = FitRow(record="est.csv", role="estimation", window=None, x0_rule="estimate",
                     fit_percent={"pitch": 80.0}, kind=_of("simulation on the estimation record"))
    assert "fit of" not in fit_table(rows).columns
    assert page_one(Summary(model=ModelText(heading="m"), fits=rows))[1][0].startswith(
        "Fit (simulation; ")
