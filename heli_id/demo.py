"""The demo: the CE150 identification chain on the bundled datasets (or on freshly generated
virtual-rig logs when the bundled folder is absent), each step fed the parameters identified
before it, with a parameter file and a PDF report per experiment and a merged rig file."""

from __future__ import annotations

import os
from typing import Iterator

from heli_id.report import write_report
from heli_id.runner import run_experiment

# (output name, experiment, data files, options, upstream output names)
CHAIN = [
    ("calibration", "sensor-calibration", ["calibration.csv"], {}, []),
    ("gravity", "gravity-torque", ["gravity_torque.csv"], {}, ["calibration"]),
    ("gravity_azim", "gravity-torque", ["gravity_torque_azim.csv"], {"axis": "azim"},
     ["calibration"]),
    ("motor_main", "motor-static", ["motor_static.csv"], {}, ["gravity"]),
    ("motor_main_physical", "motor-static", ["motor_static.csv"], {"model": "physical"},
     ["gravity"]),
    ("motor_side", "motor-static", ["motor_static_side.csv"], {"motor": "side"},
     ["gravity_azim"]),
    ("body", "body-dynamics", ["body_dynamics_03.csv", "body_dynamics_06.csv",
                               "body_dynamics_09.csv"], {}, ["motor_main"]),
    ("body_azim", "body-dynamics", ["body_dynamics_azim.csv"], {"axis": "azim"},
     ["motor_side"]),
    ("motor_dynamics", "motor-dynamics", ["motor_dynamics.csv"], {}, ["body"]),
    ("motor_dynamics_side", "motor-dynamics", ["motor_dynamics_side.csv"], {"motor": "side"},
     ["body_azim"]),
    ("cross_coupling", "cross-coupling", ["cross_coupling.csv"], {}, ["body_azim"]),
    ("gyro", "gyro-gain", ["gyro.csv"], {}, ["motor_dynamics"]),
]


def bundled_dataset() -> str | None:
    here = os.path.join(os.getcwd(), "datasets", "ce150-a")
    return here if os.path.isdir(here) else None


def run_demo(out: str, data: str | None = None) -> Iterator[str]:
    os.makedirs(out, exist_ok=True)
    data = data or bundled_dataset()
    if data is None:
        from heli_id.virtual import ce150

        data = os.path.join(out, "virtual-ce150-a")
        ce150.generate(data, seed=1, rig_id="ce150-a")
        yield f"generated virtual-rig logs in {data}"
    done: dict[str, str] = {}
    outcomes = []
    for name, exp, file, opts, ups in CHAIN:
        paths = [os.path.join(data, f) for f in file]
        missing = [p for p in paths if not os.path.exists(p)]
        if missing:
            yield f"skip {name}: {missing[0]} not found"
            continue
        o = run_experiment(exp, paths, params=[done[u] for u in ups if u in done],
                           options=opts, command=f"heli-id fit {exp} {' '.join(paths)} ...")
        pfile = os.path.join(out, f"{name}.toml")
        write_report(o, os.path.join(out, f"{name}.pdf"))
        o.params.write(pfile)
        done[name] = pfile
        outcomes.append(o)
        vals = ", ".join(f"{k} = {p.value:.4g} ± {p.stderr or 0:.2g} {p.unit}"
                         for k, p in o.result.parameters.items())
        yield f"{exp:<20} {vals}"
    if outcomes:
        from heli_id.io.params import merge_params

        rig = merge_params([done[n] for n in done if n != "motor_main_physical"])
        rig.write(os.path.join(out, "rig.toml"))
        yield f"wrote {len(done)} parameter files and reports, and rig.toml, in {out}"
