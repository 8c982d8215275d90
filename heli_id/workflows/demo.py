"""The demo: every experiment on the bundled datasets, through the batch runner.

Each bundled rig has a chain of runs (below); the manifests in ``experiments/`` are written from
the same chains (``heli-id demo --write-manifests``). From a clone the demo reads
``datasets/`` and ``experiments/``; installed elsewhere it generates the virtual rigs' logs
afresh into the output folder (the twin rotor's real thrust table is packaged with heli-id).
"""

from __future__ import annotations

import os
from typing import Iterator

# (run name, experiment, data files, options)
CE150 = [
    ("calibration", "sensor-calibration", ["calibration.csv"], {}),
    ("gravity", "gravity-torque", ["gravity_torque.csv"], {}),
    ("gravity_azim", "gravity-torque", ["gravity_torque_azim.csv"], {"axis": "azim"}),
    ("motor_main", "motor-static", ["motor_static.csv"], {}),
    ("motor_main_physical", "motor-static", ["motor_static.csv"], {"model": "physical"}),
    ("motor_side", "motor-static", ["motor_static_side.csv"], {"motor": "side"}),
    ("body", "body-dynamics", ["body_dynamics_03.csv", "body_dynamics_06.csv",
                               "body_dynamics_09.csv"], {}),
    ("body_azim", "body-dynamics", ["body_dynamics_azim.csv"], {"axis": "azim"}),
    ("motor_dynamics", "motor-dynamics", ["motor_dynamics.csv"], {}),
    ("motor_dynamics_side", "motor-dynamics", ["motor_dynamics_side.csv"], {"motor": "side"}),
    ("cross_coupling", "cross-coupling", ["cross_coupling.csv"], {}),
    ("gyro", "gyro-gain", ["gyro.csv"], {}),
    ("arx", "arx", ["arx_prbs.csv"], {"validate": "arx_prbs_validation.csv", "na": "2:6"}),
]
QUANSER = [
    ("offset", "encoder-offset", ["rest.csv"], {}),
    ("hover", "hover", ["hover.csv"], {}),
    ("static", "elevation-static", ["elev_27.csv", "elev_32.csv", "elev_37.csv", "elev_42.csv"], {}),
    ("dynamics", "elevation-dynamics", ["elev_27.csv", "elev_32.csv", "elev_37.csv",
                                        "elev_42.csv"], {}),
    ("flight", "flight-dynamics", ["flight.csv"], {}),
    ("imu", "imu-noise", ["imu_still.csv", "imu_running.csv"], {}),
    ("kalman", "kalman-tune", ["flight.csv"], {}),
]
TWIN = [
    ("com", "center-of-mass", ["center_of_mass.csv"], {}),
    ("pendulum", "pendulum-inertia", ["pendulum_1.csv", "pendulum_2.csv"], {}),
    ("principal", "principal-inertia", ["principal_inertia.csv"], {}),
    ("thrust", "thrust-curve", ["thrust_pwm.csv"], {"direction": "duty"}),
]

RIGS = [  # rig id, kind, chain, virtual-rig generator (module, seed)
    ("ce150-a", "ce150", CE150, ("ce150", 1)),
    ("ce150-b", "ce150", CE150, ("ce150", 2)),
    ("quanser-a", "quanser", QUANSER, ("quanser", 1)),
    ("twin-rotor", "twin-rotor", TWIN, ("twin_rotor", 1)),
]
DEMO_RIGS = ("ce150-a", "quanser-a", "twin-rotor")


def manifest_text(rig_id: str, kind: str, chain, data_dir: str) -> str:
    """A batch manifest (TOML, written by ``tomli_w``); ``data_dir`` is relative to the
    manifest's folder. Paths use forward slashes on every platform."""
    import tomli_w

    def rel(f):
        return os.path.join(data_dir, f).replace("\\", "/")
    runs = []
    for name, exp, files, opts in chain:
        run = {"name": name, "experiment": exp, "data": [rel(f) for f in files]}
        if opts:
            run["options"] = {k: rel(v) if k == "validate" else v for k, v in opts.items()}
        runs.append(run)
    return tomli_w.dumps({"rig": {"id": rig_id, "kind": kind}, "run": runs})


def write_manifests(folder: str, data_root: str) -> list[str]:
    from heli_id.io.atomic import refuse_empty, write_text

    refuse_empty(folder, "--write-manifests")
    os.makedirs(folder, exist_ok=True)             # the demo's own --out folder
    paths = []
    for rig_id, kind, chain, _ in RIGS:
        p = os.path.join(folder, f"{rig_id}.toml")
        write_text(p, manifest_text(rig_id, kind, chain,
                                    os.path.relpath(os.path.join(data_root, rig_id), folder)))
        paths.append(p)
    return paths


def _prepare(out: str) -> tuple[list[str], list[str]]:
    """Manifests of the demo rigs: the clone's, or generated ones with fresh virtual data."""
    here = os.getcwd()
    mans = [os.path.join(here, "experiments", f"{r}.toml") for r in DEMO_RIGS]
    if all(os.path.exists(m) for m in mans):
        return mans, []
    import importlib

    from heli_id.io.atomic import inside

    # folders inside --out are untrusted: a symbolic link there is refused, never followed
    # (every one checked before anything is generated; the logs replace links, not targets)
    data_root = os.path.join(out, "datasets")
    folder = inside(out, "manifests")
    targets = [(inside(out, "datasets", rig_id), rig_id, gen) for rig_id, _, _, gen in RIGS
               if rig_id in DEMO_RIGS]
    for target, rig_id, gen in targets:
        importlib.import_module(f"heli_id.virtual.{gen[0]}").generate(target, seed=gen[1],
                                                                       rig_id=rig_id)
    made = [t for t, _, _ in targets]
    paths = write_manifests(folder, data_root)
    return [p for p in paths if os.path.basename(p)[:-5] in DEMO_RIGS], made


def _closed_loop(result, manifests) -> Iterator[str]:
    """The identified CE150 in the loop with the virtual rig's PID, against its closed-loop
    log (manual 3.11.2), the nonlinear and the linearised model on one plot."""
    from heli_id.workflows.batch import load_manifest
    from heli_id.report import write_report
    from heli_id.workflows.validate import validate_closed_loop

    man = next((load_manifest(m) for m in manifests if load_manifest(m).rig_id == result.rig_id),
               None)
    if man is None or man.kind != "ce150" or not result.params_path or result.failed:
        return
    data = os.path.dirname(man.runs[0].data[0])
    log, pid = os.path.join(data, "closed_loop_pid.csv"), os.path.join(data, "pid.toml")
    if not (os.path.exists(log) and os.path.exists(pid)):
        return
    v = validate_closed_loop(result.params_path, log, pid, linear=True,
                             command=f"heli-id validate {result.params_path} {log} "
                                     f"--controller {pid} --linear")
    path = os.path.join(os.path.dirname(result.params_path), "closed_loop.pdf")
    write_report(v.document(), path)
    for model, fits in v.closed_loop.items():
        yield (f"  closed loop, {model}: " + ", ".join(f"{k} {f:.1f} %" for k, f in fits.items())
               + f" ({path})")


def run_demo(out: str) -> Iterator[str]:
    from heli_id.io.atomic import refuse_empty
    from heli_id.workflows.batch import run_batch

    refuse_empty(out, "--out")
    os.makedirs(out, exist_ok=True)
    manifests, made = _prepare(out)
    for m in made:
        yield f"generated virtual-rig logs in {m}"
    lines: list[str] = []
    results = run_batch(manifests, out, progress=lines.append)
    yield from lines
    for r in results:
        yield (f"{r.rig_id}: {sum(s.state in ('done', 'reused') for s in r.statuses)}/"
               f"{len(r.statuses)} runs, parameters in "
               f"{r.params_path or 'none (no run succeeded)'}, report {r.report_path}")
        for s in r.statuses:
            if s.state in ("failed", "skipped"):
                yield f"  {s.state}: {s.name}: {s.message}"
        yield from _closed_loop(r, manifests)
    yield f"summary: {os.path.join(out, 'summary.csv')}, {os.path.join(out, 'comparison.pdf')}"
