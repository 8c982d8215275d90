"""Drawing reports. The helper process (heli_id.report.background): the reports it draws are
the ones drawn in process, a refusal comes back as the same one line, a helper that dies
costs nothing but time, and a failing fit leaves neither a report nor a process behind.
Dense scatters are images."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from tests.conftest import ROOT

HELPER = sys.platform.startswith("linux") and len(os.sched_getaffinity(0)) >= 2
needs_helper = pytest.mark.skipif(not HELPER, reason="the helper runs on Linux with 2+ cores")


def _python(code: str, tmp_path, env=None):
    """Run ``code`` in a fresh interpreter (no matplotlib imported yet, as in a command)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})


DOC = """
    import os, signal, sys
    import numpy as np
    from heli_id.errors import InputError
    from heli_id.report.background import drawer
    from heli_id.report.document import Document
    from heli_id.report.figures import Figure, Series
    t = np.linspace(0, 10, 500)
    fig = Figure("step", "time [s]", "elevation [rad]",
                 [Series(t, 1 - np.exp(-t), "measured", "points"),
                  Series(t, 1 - np.exp(-t), "model")], caption="a step")
    doc = Document("heli-id test report", [("Parameters", ["tau = 1 s"])], [fig])
"""


def _pages(path) -> int:
    return path.read_bytes().count(b"/Type /Page\n") or path.read_bytes().count(b"/Type /Page ")


@needs_helper
def test_helper_draws_the_same_report_as_the_process(tmp_path):
    r = _python(DOC + """
    with drawer(True) as d:
        used = d._pid is not None
        d.write_report(doc, "helper.pdf")
        figs = d.write_figures([fig], "figs", "test", "svg")
    print(used, "matplotlib" in sys.modules, figs)
    from heli_id.report import write_report
    write_report(doc, "local.pdf")
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    used, imported, _ = r.stdout.split(" ", 2)
    assert used == "True" and imported == "False"    # drawn in the helper, not here
    helper, local = tmp_path / "helper.pdf", tmp_path / "local.pdf"
    assert helper.read_bytes()[:5] == b"%PDF-"
    assert _pages(helper) == _pages(local) == 2
    # the same drawing: the sizes differ only by the creation dates
    assert abs(helper.stat().st_size - local.stat().st_size) < 64
    assert (tmp_path / "figs" / "test_step.svg").read_text().count("<path") > 10


@needs_helper
def test_refusal_in_the_helper_is_the_same_one_line(tmp_path):
    r = _python(DOC + """
    with drawer(True) as d:
        try:
            d.write_figures([fig], "figs", "test", "bmp")
        except InputError as e:
            print("refused:", e)
        d.write_report(doc, "after.pdf")       # the helper goes on after a refusal
        print("alive", d._pid is not None)
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert "refused: --format bmp: choose one of pdf, png, svg, pgf" in r.stdout
    assert "alive True" in r.stdout and (tmp_path / "after.pdf").exists()


@needs_helper
def test_a_dead_helper_costs_only_time(tmp_path):
    r = _python(DOC + """
    with drawer(True) as d:
        os.kill(d._pid, signal.SIGKILL)
        d.write_report(doc, "fallback.pdf")
        print("helper", d._pid, "local", "matplotlib" in sys.modules)
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["helper", "None", "local", "True"]
    assert _pages(tmp_path / "fallback.pdf") == 2


@needs_helper
@pytest.mark.parametrize("how", ["dies", "fails"])
def test_a_helper_that_dies_or_fails_mid_job_costs_only_time(tmp_path, how):
    # the helper is a fork: what is patched here before it starts holds in it too
    r = _python(DOC + f"""
    import heli_id.report.background as bg
    parent, local = os.getpid(), bg._local
    def patched(job):
        if os.getpid() != parent:
            if "{how}" == "dies":
                os._exit(3)
            raise RuntimeError("a drawing bug")
        return local(job)
    bg._local = patched
    with drawer(True) as d:
        assert d._pid is not None
        d.write_report(doc, "fallback.pdf")
        print("helper", d._pid, "local", "matplotlib" in sys.modules)
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["helper", "None", "local", "True"]
    assert _pages(tmp_path / "fallback.pdf") == 2
    assert [p.name for p in tmp_path.iterdir()] == ["fallback.pdf"]


@needs_helper
def test_what_cannot_travel_is_drawn_here_and_a_closed_stdout_is_no_error(tmp_path):
    r = _python(DOC + """
    class Title(str):                   # a title that cannot be pickled, yet can be drawn
        def __reduce_ex__(self, protocol):
            raise TypeError("not picklable")
    odd = Document(Title("heli-id odd title"), doc.sections, doc.figures)
    out, sys.stdout = sys.stdout, None  # as when the command's stdout is closed
    with drawer(True) as d:
        used = d._pid is not None
        d.write_report(odd, "odd.pdf")
    sys.stdout = out
    print(used, "matplotlib" in sys.modules)
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True"]          # started, then drawn here
    assert _pages(tmp_path / "odd.pdf") == 2


@needs_helper
def test_an_interrupted_command_leaves_no_report_and_no_helper(tmp_path):
    r = _python(DOC + """
    import signal, time
    t = np.linspace(0, 100, 20000)
    many = Document("many pages", [], [Figure(f"f{k}", "t [s]", "y [1]",
                                              [Series(t, np.sin(k * t), "y")])
                                       for k in range(60)])
    def interrupt(signum, frame):
        raise KeyboardInterrupt
    try:
        with drawer(True) as d:
            pid = d._pid
            d._wait_ready()
            signal.signal(signal.SIGALRM, interrupt)
            signal.setitimer(signal.ITIMER_REAL, 0.3)     # while the helper draws
            d.write_report(many, "many.pdf")
        print("not interrupted")
    except KeyboardInterrupt:
        try:
            os.waitpid(pid, os.WNOHANG)
            print("helper not reaped")
        except ChildProcessError:
            print("interrupted")
    """, tmp_path)
    assert r.stdout.split() == ["interrupted"], r.stdout + r.stderr
    assert list(tmp_path.iterdir()) == []      # no report, no temporary file


def test_a_helper_whose_command_died_writes_nothing(tmp_path):
    from heli_id.report.background import _draw_job
    from heli_id.report.document import Document

    with pytest.raises(KeyboardInterrupt):
        _draw_job(("report", (Document("orphan", [("a", ["b"])]), str(tmp_path / "o.pdf")),
                   {}), parent=-1)
    assert list(tmp_path.iterdir()) == []
    _draw_job(("report", (Document("alive", [("a", ["b"])]), str(tmp_path / "a.pdf")), {}),
              parent=os.getppid())
    assert [p.name for p in tmp_path.iterdir()] == ["a.pdf"]


def test_no_helper_where_it_cannot_pay(tmp_path):
    r = _python("""
    import matplotlib
    from heli_id.report.background import drawer
    with drawer(True) as d:
        print(d._pid)
    with drawer(False) as d:
        print(d._pid)
    """, tmp_path)
    assert r.stdout.split() == ["None", "None"], r.stderr
    r = _python(DOC + """
    with drawer(True) as d:
        print(d._pid)
    """, tmp_path, env={"HELI_ID_REPORT_HELPER": "0"})
    assert r.stdout.split() == ["None"], r.stderr


def test_fit_with_a_report_as_a_command(rig, tmp_path):
    """The command as a user runs it (with the helper where it is used): the report is
    written with the parameter file; a refused input leaves neither."""
    cal = rig["files"]["calibration.csv"]
    out = tmp_path / "cal.toml"
    r = subprocess.run([sys.executable, "-m", "heli_id", "fit", "sensor-calibration", cal,
                        "-o", str(out)], capture_output=True, text=True, cwd=tmp_path,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert _pages(tmp_path / "cal.pdf") >= 2 and out.exists()

    bad = tmp_path / "bad.csv"
    bad.write_text("t,u1\n0,0.1\n0.01,0.2\n")
    r = subprocess.run([sys.executable, "-m", "heli_id", "fit", "body-dynamics", str(bad),
                        "--params", str(out), "-o", str(tmp_path / "b.toml")],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "b.pdf").exists() and not (tmp_path / "b.toml").exists()


def test_dense_scatter_is_drawn_as_an_image(tmp_path):
    """Beyond DENSE points a scatter is an image in the PDF (small, quick to open); the
    lines, the axes and a sparse scatter stay vectors."""
    import numpy as np

    from heli_id.report import write_report
    from heli_id.report.document import Document
    from heli_id.report.figures import Figure, Series
    from heli_id.report.pdf import DENSE

    rng = np.random.default_rng(1)
    for n, image in ((DENSE // 2, False), (20 * DENSE, True)):
        x = rng.normal(size=n)
        fig = Figure("scatter", "x [1]", "y [1]", [Series(x, 2 * x + rng.normal(size=n),
                                                          "samples", "points"),
                                                   Series([-3, 3], [-6, 6], "fit")])
        path = tmp_path / f"s{n}.pdf"
        write_report(Document("scatter", [], [fig]), path)
        assert (b"/Subtype /Image" in path.read_bytes()) is image, n
    # 20 000 markers as vectors are about 320 kB (and 3x the drawing time); as an image 36 kB
    assert (tmp_path / f"s{20 * DENSE}.pdf").stat().st_size < 100_000


# ------------------------------------------------------------------ figures that inform
def test_autocorrelation_of_a_500_hz_record_spans_its_correlation_length():
    """AR(1) residuals at 500 Hz with a correlation length of hundreds of samples: the figure
    reaches past that length (25 lags would be ≈ 1 throughout), labelled in seconds with
    samples on a second axis, and its last lags lie inside the band."""
    import numpy as np

    from heli_id.solvers.residuals import Trace, check_simulation
    from heli_id.solvers.uncertainty import correlation_length
    from heli_id.report.figures import simulation_figures

    rng = np.random.default_rng(5)
    n, a = 20000, 0.98                        # ρ(k) = 0.98^k: inside ±2.6/√n after ~ 190 lags
    e = np.zeros(n)
    w = rng.standard_normal(n)
    for k in range(1, n):
        e[k] = a * e[k - 1] + w[k]
    t = np.arange(n) / 500.0
    u = rng.standard_normal(n)
    check = check_simulation([Trace(t, e + np.sin(t), np.sin(t), u, "r")])
    ell = correlation_length(e)
    assert 100 < ell < 1500
    (ac,) = [f for f in simulation_figures("x", [Trace(t, e + np.sin(t), np.sin(t), u, "r")],
                                           check, "y", "rad", "u")
             if f.name.endswith("autocorrelation")]
    lags_s = np.asarray(ac.series[0].x)
    assert ac.xlabel == "lag [s]" and ac.x2 == ("lag [samples]", pytest.approx(500.0))
    assert lags_s[-1] * 500 >= ell and lags_s[-1] * 500 >= 2 * ell - 5
    rho = np.asarray(ac.series[0].y)
    assert rho[0] > 0.95 and abs(rho[-1]) < 0.2          # from ≈ 1 down to the band's size
    assert f"correlation length {ell} samples" in ac.caption


def test_a_cost_slice_shows_both_sides_of_its_parabola():
    """Two nearly collinear regressors: the published (marginal) error of θ₁ is ~20 times the
    slice's own width. The slice is drawn over ±3 of its width, which equals s/√((AᵀA)₁₁)
    (the cost is exactly quadratic), and rises to about 9 on both sides."""
    import numpy as np

    from heli_id.solvers.profiles import slices
    from heli_id.report.figures import cost_figures

    rng = np.random.default_rng(2)
    x = rng.standard_normal(400)
    A = np.column_stack([x, x + 0.05 * rng.standard_normal(400)])
    y = A @ [1.0, 2.0] + 0.1 * rng.standard_normal(400)
    th, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ th
    s2 = r @ r / (400 - 2)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(A.T @ A)))
    curves = slices(lambda p: y - A @ p, th, se, ["a", "b"], [0, 1], float(r @ r), s2)
    w = np.sqrt(s2 / (A.T @ A)[0, 0])
    assert se[0] > 10 * w
    assert curves.widths["a"] == pytest.approx(w, rel=1e-6)
    g, d = map(np.asarray, curves.curves["a"])
    assert g[0] == pytest.approx(th[0] - 3 * w) and g[-1] == pytest.approx(th[0] + 3 * w)
    assert d[0] == pytest.approx(9.0, rel=1e-6) and d[-1] == pytest.approx(9.0, rel=1e-6)
    assert np.argmin(d) == len(d) // 2 and d.min() == pytest.approx(0.0, abs=1e-9)
    (fig,) = cost_figures(slices(lambda p: y - A @ p, th, se, ["a", "b"], [0], float(r @ r),
                                 s2), {"a": "1"})
    assert "slice" in fig.caption and "profile" in fig.caption and "wider" in fig.caption


def test_fifty_fits_figures_leave_no_figure_open():
    """A notebook loop: 50 fits' .figures() raise no matplotlib warning and leave nothing open
    in pyplot; the figures still draw."""
    import io
    import warnings

    import matplotlib.pyplot as plt

    from heli_id import api

    fits = [api.fit("sensor-calibration", os.path.join(ROOT, "datasets", "ce150-a",
                                                       "calibration.csv")) for _ in range(50)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        figs = []
        for f in fits:
            figs = f.figures()
            assert figs
    assert plt.get_fignums() == []
    buf = io.BytesIO()
    figs[0].savefig(buf, format="png")
    assert buf.getvalue()[:4] == b"\x89PNG"
