"""Performance against baselines, measured in one run on the same data (quality.md, issue 14).

    python benchmarks/run.py [--quick] [CASE ...]

Every whole-process figure is what a user runs: a fresh interpreter, bytecode written and
reused (PYTHONDONTWRITEBYTECODE unset for the children), the best of several runs after a
warm-up, and the rows compared in one run measured under the same load.

Cases (default: all):
  floor       the import floor (python -c "import numpy, casadi") and the installed scipy's
              import times on top of it
  small       fit tf / fit arx, 1 and 2 poles on 1 000 samples, against the floor
  large       fit tf, 2 poles on 200 000 samples (goal 10 s); fit arx on a 1 000 000-row CSV
              (goal 3 s), peak memory printed
  body        the body-dynamics fit (I, B, ψ0, ψ'0 of a release) on 4 000 samples and on a
              60 000-sample staircase, heli-id's engine against the scipy approach
              (least_squares over solve_ivp) and an expert's hand-written CasADi multiple
              shooting with IPOPT, in process; --quick skips the 60 000-sample scipy fit
  process     whole processes: heli-id fit body-dynamics (the command) against the expert's
              60-line CasADi LM script, the IPOPT script and the scipy script
  greybox     fit greybox on the CTU lab's real 3-DOF log from nlgreyest's poor start,
              whole process, against least_squares over a numpy RK4 (needs ../shared/real)
  arx         ARX on 1 000 000 samples against a bare numpy.linalg.lstsq of the regressor
  hw          fit hw (dead zone, tf(2, 1), saturation, x0 zero) on the 2-DOF lab's whole pitch
              log, whole process, against least_squares over scipy's ZOH from one start
              (needs ../shared/real)
  batch       the bundled lab's batch, first run and an unchanged rerun (--jobs 2)
  report      a fit with its PDF report and without
  help        heli-id --help
Prints one table: case, heli-id time, baseline time, ratio (baseline / heli-id), and the
relative cost difference where both minimise the same cost; then the machine's core count.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import baselines  # noqa: E402

REAL = os.path.join(os.path.dirname(ROOT), "shared", "real", "quanser-3dof-ctu", "meas3b.csv")
ROWS: list[tuple] = []


def row(name, data, th, tb, dc=float("nan"), note=""):
    ROWS.append((name, data, th, tb, tb / th if th and tb == tb else float("nan"), dc, note))


def timed(fn, *a):
    t0 = time.perf_counter()
    out = fn(*a)
    return time.perf_counter() - t0, out


def process(cmd) -> float:
    return run_process(cmd)[0]


def _truth():
    from heli_id.virtual import ce150 as v

    return v.draw_truth(1)


def release_record(duration=40.0):
    from heli_id.virtual import ce150 as v

    tr = _truth()
    rec = v._release(tr, np.random.default_rng(3), "elev", 0.35, 0.25, duration, tr["B_elev"])
    return tr, rec["t"], rec["u1"], rec["y_elev"]


def stair_record():
    """A 600 s staircase of u1 (azimuth fixed), settled at its first level: 60 000 samples."""
    from heli_id.models import ce150
    from heli_id.virtual import ce150 as v

    tr = _truth()
    levels = [0.3, 0.35, 0.4, 0.32, 0.25, 0.3, 0.38, 0.42, 0.36, 0.3] * 2
    t, u = v.staircase(levels, 30.0)
    eq = ce150.equilibrium(tr, u1=levels[0], config=ce150.AZIMUTH_FIXED)
    _, Y = ce150.simulate(tr, t, np.column_stack([u, 0 * u]), x0=eq["x"],
                          config=ce150.AZIMUTH_FIXED)
    return tr, t, u, v.Sensor(np.random.default_rng(4), tr["k_elev"])(Y[:, 0])


def _files(data, folder):
    """The record as a CSV and the truth as a parameter file, for the whole processes."""
    from heli_id.io.params import Parameter, ParameterSet
    from heli_id.io.csv import write_csv
    from heli_id.models import ce150

    tr, t, u1, y = data
    rec = os.path.join(folder, f"body_{t.size}.csv")
    write_csv(rec, {"t": t, "u1": u1, "y_elev": y}, {"rig": "bench", "u1": float(u1[0])})
    truth = os.path.join(folder, "truth.toml")
    ParameterSet({k: Parameter(float(v), ce150.UNITS.get(k, "1")) for k, v in tr.items()
                  if isinstance(v, (int, float))}, rig_id="bench",
                 rig_kind="ce150").write(truth)
    return rec, truth


def case_body(quick):
    for label, data in (("4 000", release_record()), ("60 000", stair_record())):
        tr, t, u1, y = data
        timed(baselines.heli_body, *data)                    # warm: kernels built and cached
        th, (ch, vh) = timed(baselines.heli_body, *data)
        te, (ce, ve) = timed(baselines.expert_body, *data)
        row("body-dynamics engine vs expert CasADi MS (in process)", f"{label} samples", th,
            te, abs(ch - ce) / ce, f"I {vh[0]:.6g} vs {ve[0]:.6g}")
        if quick and t.size > 10000:
            continue
        ts, (cs, vs) = timed(baselines.scipy_body, *data)
        row("body-dynamics engine vs scipy (in process)", f"{label} samples", th, ts,
            abs(ch - cs) / cs, f"I {vh[0]:.6g} vs {vs[0]:.6g}")


def case_process(quick):
    """Whole processes on the 4 000-sample release (and the 60 000-sample staircase unless
    --quick): the command, the expert's 60-line CasADi LM script, the IPOPT script and the
    scipy script, measured in one run (bytecode cached, best of three after a warm-up)."""
    py = sys.executable
    here = os.path.join(ROOT, "benchmarks", "baselines.py")
    f = floor()
    with tempfile.TemporaryDirectory() as d:
        cases = [("4 000", release_record())] + ([] if quick else [("60 000", stair_record())])
        for label, data in cases:
            rec, truth = _files(data, d)
            cmd = [py, "-m", "heli_id", "fit", "body-dynamics", rec, "--params", truth,
                   "--method", "nonlinear", "--no-report", "--json"]
            tc = best_of(cmd)[0]
            te = best_of([py, here, "expert-lm-body", rec, truth])[0]
            row("heli-id fit body-dynamics vs expert CasADi LM script (whole process)",
                f"{label} samples", tc, te, note=f"mapaccum RK4, AD Jacobian, numpy LM; import "
                f"floor {f:.2f} s")
            ti = best_of([py, here, "expert-body", rec, truth], 2)[0]
            row("heli-id fit body-dynamics vs expert CasADi MS + IPOPT (whole process)",
                f"{label} samples", tc, ti)
            if data[1].size < 10000:
                ts = best_of([py, here, "scipy-body", rec, truth], 1)[0]
                row("heli-id fit body-dynamics vs scipy least_squares + solve_ivp (whole "
                    "process)", f"{label} samples", tc, ts, note="goal: ratio >= 5")


def case_greybox():
    if not os.path.exists(REAL):
        return
    py = sys.executable
    cmd = [py, "-m", "heli_id", "fit", "greybox", REAL, "--model", "quanser-laas", "--x0",
           "zero", "--no-report", "--json"]
    process(cmd)
    th = min(process(cmd) for _ in range(2))
    tb = process([py, os.path.join(ROOT, "benchmarks", "baselines.py"), "scipy-greybox", REAL])
    row("fit greybox meas3b (nlgreyest's start) vs scipy (whole process)", "7 328 samples, 9 "
        "parameters", th, tb, note="heli-id lifts to multiple shooting by itself; global "
        "search, 8 starts")
    t0 = min(process(cmd + ["--starts", "0"]) for _ in range(2))
    row("fit greybox meas3b: the global search (8 starts) vs the start alone (--starts 0)",
        "7 328 samples, 9 parameters", th, t0, note="ratio < 1: the search's cost (goal "
        "within 2x)")


PITCH = os.path.join(os.path.dirname(ROOT), "shared", "real", "heli2dof-lab", "pitch_may19_1.csv")


def _last_line(cmd) -> str:
    out = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def case_hw():
    import json

    if not os.path.exists(PITCH):
        return
    py = sys.executable
    cmd = [py, "-m", "heli_id", "fit", "hw", PITCH, "--input", "v_pitch", "--output", "pitch",
           "--input-nonlinearity", "deadzone", "--output-nonlinearity", "saturation",
           "--poles", "2", "--zeros", "1", "--x0", "zero", "--no-report", "--json"]
    th = min(process(cmd) for _ in range(2))
    base = [py, os.path.join(ROOT, "benchmarks", "baselines.py"), "scipy-hw", PITCH]
    tb = process(base)
    ch = json.loads(_last_line(cmd))["diagnostics"]["ssr"]
    cb = float(_last_line(base).split("cost ")[1].split(",")[0])
    row("fit hw pitch_may19_1 vs scipy least_squares (whole process)", "3 278 samples, "
        "9 parameters", th, tb, (cb - ch) / ch, note="heli-id: linear start + threshold "
        "multi-start; scipy: one start")


def case_arx():
    from heli_id.kinds.arx.estimator import arx_regressor, fit_arx_ls

    rng = np.random.default_rng(0)
    n = 1_000_000
    u = rng.standard_normal(n)
    e = 0.01 * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):   # y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 0.5 u(k-1) + e
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + e[k]
    fit_arx_ls(y, u[:, None], 2, [2], [1])
    th = min(timed(fit_arx_ls, y, u[:, None], 2, [2], [1])[0] for _ in range(3))
    Phi, Y = arx_regressor(y, u[:, None], 2, [2], [1])
    np.linalg.lstsq(Phi, Y, None)
    tb = min(timed(np.linalg.lstsq, Phi, Y, None)[0] for _ in range(3))
    row("ARX vs bare lstsq", "1 000 000 samples", th, tb, note="na=2 nb=2 nk=1")


def case_batch():
    manifests = sorted(os.path.join(ROOT, "experiments", f)
                       for f in os.listdir(os.path.join(ROOT, "experiments"))
                       if f.endswith(".toml"))
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "heli_id", "batch", *manifests, "--out", out, "--jobs", "2"]
        first = process(cmd)
        rerun = process(cmd)
    row("batch rerun, unchanged (heli-id) vs first run (baseline)", "experiments/*.toml, "
        "--jobs 2", rerun, first, note="goal: rerun <= 10 % of the first run")


def _env(extra=None) -> dict:
    """What a user's shell gives: bytecode written and reused (PYTHONDONTWRITEBYTECODE unset)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, **(extra or {})}


def run_process(cmd, env=None) -> tuple[float, float, float]:
    """(wall [s], CPU of the process and its children [s], peak memory [MB]) of one fresh
    process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=ROOT, env=_env(env), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    err = p.stderr.read().decode(errors="replace")
    p.stderr.close()
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{err[-2000:]}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024


def cpu_process(cmd, env=None) -> tuple[float, float]:
    return run_process(cmd, env)[:2]


def best_of(cmd, k: int = 3, env=None) -> tuple[float, float, float]:
    """The fastest of k fresh processes after one warm-up (bytecode compiled, kernels
    cached): (wall, CPU, peak memory MB) of that run."""
    run_process(cmd, env)
    return min((run_process(cmd, env) for _ in range(k)), key=lambda r: r[0])


def floor() -> float:
    return best_of([sys.executable, "-c", "import numpy, casadi"], 5)[0]


def case_floor():
    """The import floor and the installed scipy's import times, fresh processes."""
    import scipy

    f = floor()
    row("import floor: python -c 'import numpy, casadi'", "fresh process", f, float("nan"),
        note="every whole-process row below is against this")
    for mod in ("scipy.linalg", "scipy.optimize", "scipy.signal", "scipy.stats"):
        t = best_of([sys.executable, "-c", f"import numpy, casadi, {mod}"], 3)[0]
        row(f"import {mod} (scipy {scipy.__version__}) on top of the floor", "fresh process",
            t - f, float("nan"), note="what a fit that imports it pays")


def _tf_record(folder, n, poles=2, T=0.01, seed=5):
    """A held random-step input through 1.5·4/(s² + 1.2s + 4) (or 3/(s + 3)) plus white noise,
    as a CSV of n rows."""
    from heli_id.kinds.tf import regressors
    from heli_id.io.csv import write_csv

    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1, 1, n // 50 + 1), 50)[:n]
    A, b = (np.array([1.0, 1.2, 4.0]), 6.0) if poles == 2 else (np.array([1.0, 3.0]), 3.0)
    y = regressors(A, u, T, 0, "zero")[:, 0] * b + 0.02 * rng.standard_normal(n)
    path = os.path.join(folder, f"tf_{poles}_{n}.csv")
    write_csv(path, {"t": np.arange(n) * T, "u": u, "y": y}, {"rig": "bench"})
    return path


def _arx_csv(folder, n):
    """y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 0.5 u(k-1) + e as an n-row CSV (numpy's writer)."""
    from heli_id.solvers.recursion import lfilter

    rng = np.random.default_rng(0)
    u = rng.standard_normal(n)
    y = lfilter([0.0, 0.5], [1.0, -1.5, 0.7], u) + lfilter([1.0], [1.0, -1.5, 0.7],
                                                           0.01 * rng.standard_normal(n))
    path = os.path.join(folder, f"arx_{n}.csv")
    with open(path, "w") as fh:
        fh.write("# rig: bench\nt [s],u,y\n")
        np.savetxt(fh, np.column_stack([np.arange(n) * 0.01, u, y]), fmt="%.10g", delimiter=",")
    return path


def case_small():
    """Small fit tf / fit arx (1 000 samples) as whole processes, against the import floor."""
    f = floor()
    with tempfile.TemporaryDirectory() as d:
        for poles in (1, 2):
            rec = _tf_record(d, 1000, poles)
            cmd = [sys.executable, "-m", "heli_id", "fit", "tf", rec, "--input", "u", "--output",
                   "y", "--poles", str(poles), "--json", "--no-report"]
            t = best_of(cmd)[0]
            row(f"fit tf, {poles} pole(s) vs the import floor (whole process)", "1 000 samples",
                t, f, note=f"goal: within 0.3 s of the floor (here +{t - f:.2f} s)")
            cmd = [sys.executable, "-m", "heli_id", "fit", "arx", rec, "--input", "u", "--output",
                   "y", "--na", str(poles), "--nb", "1", "--json", "--no-report"]
            t = best_of(cmd)[0]
            row(f"fit arx, na={poles} vs the import floor (whole process)", "1 000 samples", t, f,
                note=f"goal: within 0.3 s of the floor (here +{t - f:.2f} s)")


def case_large():
    """fit tf (2 poles) on 200 000 samples; fit arx on a 1 000 000-row CSV; whole processes."""
    with tempfile.TemporaryDirectory() as d:
        rec = _tf_record(d, 200_000, 2)
        cmd = [sys.executable, "-m", "heli_id", "fit", "tf", rec, "--input", "u", "--output", "y",
               "--poles", "2", "--json", "--no-report"]
        w, c, mem = best_of(cmd, 1)
        row("fit tf, 2 poles (whole process)", "200 000 samples", w, 10.0,
            note=f"baseline: the goal, 10 s; CPU {c:.1f} s, peak {mem:.0f} MB")
        rec = _arx_csv(d, 1_000_000)
        cmd = [sys.executable, "-m", "heli_id", "fit", "arx", rec, "--input", "u", "--output", "y",
               "--na", "2", "--nb", "1", "--decimate", "1", "--json", "--no-report"]
        w, c, mem = best_of(cmd, 2)
        row("fit arx on a CSV (whole process)", "1 000 000 rows", w, 3.0,
            note=f"baseline: the goal, 3 s; CPU {c:.1f} s, peak {mem:.0f} MB")


def case_report():
    from heli_id.virtual import ce150 as v

    with tempfile.TemporaryDirectory() as d:
        files = v.generate(d, seed=2, rig_id="bench")
        for exp, rec in (("body-dynamics", "body_dynamics_06.csv"),
                         ("sensor-calibration", "calibration.csv")):
            base = [sys.executable, "-m", "heli_id", "fit", exp, os.path.join(d, rec),
                    "--params", files["truth.toml"]]
            out = base + ["-o", os.path.join(d, "o.toml")]
            cpu_process(base + ["--no-report"])
            tn, cn = min(cpu_process(base + ["--no-report"]) for _ in range(3))
            th, ch = min(cpu_process(out) for _ in range(3))
            ti, ci = min(cpu_process(out, {"HELI_ID_REPORT_HELPER": "0"}) for _ in range(3))
            row(f"fit {exp}: with report (heli-id) vs without (baseline)", "whole process", th,
                tn, note=f"goal: ratio >= 0.5 (with its report at most 2x the fit); the "
                f"report's own time {(th - tn) / tn:.2f}x the fit's; CPU {ch:.2f} s vs {cn:.2f} s")
            row(f"fit {exp}: report by the helper process (heli-id) vs in process (baseline)",
                "whole process", th, ti, note=f"CPU {ch:.2f} s vs {ci:.2f} s: the helper "
                "imports matplotlib while the fit runs")


def case_help():
    best = min(process([sys.executable, "-m", "heli_id", "--help"]) for _ in range(5))
    row("heli-id --help", "whole process", best, float("nan"), note="goal < 0.5 s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=["floor", "process", "small", "large", "report",
                                                  "greybox", "body", "arx", "batch", "hw", "help"])
    ap.add_argument("--quick", action="store_true", help="skip the 60 000-sample scipy fits")
    args = ap.parse_args()
    for c in args.cases:
        {"floor": case_floor, "small": case_small, "large": case_large,
         "body": lambda: case_body(args.quick), "process": lambda: case_process(args.quick),
         "greybox": case_greybox, "arx": case_arx, "hw": case_hw, "batch": case_batch,
         "report": case_report, "help": case_help}[c]()
    print("| case | data | heli-id [s] | baseline [s] | ratio | cost rel. diff | note |")
    print("|---|---|---|---|---|---|---|")
    for name, data, th, tb, ratio, dc, note in ROWS:
        def f(v, p=3):
            return "" if v != v else f"{v:.{p}g}"
        print(f"| {name} | {data} | {f(th)} | {f(tb)} | {f(ratio)} | {f(dc, 2)} | {note} |")
    print(f"\n{os.cpu_count()} cores; kernels compiled: "
          f"{'no (HELI_ID_NO_COMPILE)' if os.environ.get('HELI_ID_NO_COMPILE') else 'yes'}")


if __name__ == "__main__":
    main()
