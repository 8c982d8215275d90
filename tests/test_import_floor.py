"""The import floor (issue 25): a fit costs its numbers, not scipy's import.

Each experiment of the bundled labs' manifests is fitted in a fresh interpreter (its first run
in ``experiments/*.toml``, the rig's truth as upstream parameters, no report), and the heavy
modules it imported are compared with what it is allowed: with scipy 1.17, ``scipy.optimize``
alone takes 1.2–1.8 s to import, ``scipy.signal`` 2.4 s, ``scipy.stats`` 1.4 s, where numpy and
casadi together take 0.4 s. Allowed only where the experiment's numbers need them (listed
with the reason); a module in the list that an experiment no longer imports fails too, so
that the list stays the truth.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("scipy.optimize", "scipy.stats", "scipy.signal", "scipy.integrate", "scipy.linalg",
         "scipy.special", "pandas", "matplotlib")

# experiment -> the heavy modules its fit needs, and why
ALLOWED: dict[str, dict[str, str]] = {
    "gyro-gain": {"scipy.signal": "savgol_filter/lfilter for the rate's derivative",
                  "scipy.stats": "imported by scipy.signal",
                  "scipy.optimize": "imported by scipy.signal",
                  "scipy.integrate": "imported by scipy.signal",
                  "scipy.linalg": "imported by scipy.signal",
                  "scipy.special": "imported by scipy.signal"},
    "flight-dynamics": {"scipy.signal": "savgol_filter", "scipy.integrate": "cumulative_trapezoid",
                        "scipy.stats": "imported by scipy.signal",
                        "scipy.optimize": "imported by scipy.signal",
                        "scipy.linalg": "imported by scipy.signal",
                        "scipy.special": "imported by scipy.signal"},
    "imu-noise": {"scipy.signal": "welch spectra", "scipy.stats": "imported by scipy.signal",
                  "scipy.optimize": "imported by scipy.signal",
                  "scipy.integrate": "imported by scipy.signal",
                  "scipy.linalg": "imported by scipy.signal",
                  "scipy.special": "imported by scipy.signal"},
    "kalman-tune": {"scipy.optimize": "minimize over the noise covariances",
                    "scipy.linalg": "expm of the continuous model",
                    "scipy.special": "imported by scipy.optimize"},
}


def _first_runs() -> dict[str, tuple[str, dict]]:
    """experiment -> (the code that fits its first run of a bundled manifest, rig)."""
    out: dict[str, tuple[str, dict]] = {}
    for manifest in sorted((ROOT / "experiments").glob("*.toml")):
        doc = tomllib.loads(manifest.read_text())
        rig = doc["rig"]["id"]
        for run in doc["run"]:
            if run["experiment"] in out:
                continue
            data = [str((manifest.parent / d).resolve()) for d in run["data"]]
            truth = ROOT / "datasets" / rig / "truth.toml"
            opts = {k: (str((manifest.parent / v).resolve())
                        if isinstance(v, str) and (manifest.parent / v).exists() else v)
                    for k, v in run.get("options", {}).items()}
            out[run["experiment"]] = (rig, dict(data=data, options=opts,
                                                params=[str(truth)] if truth.exists() else []))
    out["tf"] = ("ce150-a", dict(data=[str(ROOT / "datasets/ce150-a/motor_dynamics_side.csv")],
                                 options=dict(input="u2", output="y_azim", poles=2, zeros=0),
                                 params=[]))
    return out


RUNS = _first_runs()
PROBE = r"""
import json, sys
sys.path.insert(0, {root!r})
from heli_id.workflows.runner import run_experiment
spec = json.loads({spec!r})
run_experiment({name!r}, spec["data"], params=spec["params"], options=spec["options"])
heavy = {heavy!r}
print(json.dumps([m for m in heavy if m in sys.modules]))
"""


def probe(name: str) -> list[str]:
    """The heavy modules the experiment's fit imported, in a fresh interpreter."""
    code = PROBE.format(root=str(ROOT), spec=json.dumps(RUNS[name][1]), name=name, heavy=HEAVY)
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, f"{name}: the probe failed:\n{p.stderr[-2000:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


# the experiments whose numbers need scipy anyway: probed in the slow run only
CASES = [pytest.param(n, marks=pytest.mark.slow) if n in ALLOWED else n for n in sorted(RUNS)]


@pytest.mark.parametrize("name", CASES)
def test_a_fit_imports_only_what_its_numbers_need(name):
    got = probe(name)
    allowed = ALLOWED.get(name, {})
    extra = sorted(set(got) - set(allowed))
    assert not extra, f"{name} imports {extra} without need (allowed: {sorted(allowed)})"
    stale = sorted(set(allowed) - set(got))
    assert not stale, f"{name} no longer imports {stale}: drop them from ALLOWED"


def test_the_list_names_only_probed_experiments():
    assert {"tf", "arx", "body-dynamics", "sensor-calibration", "motor-static"} <= set(RUNS)
    assert set(ALLOWED) <= set(RUNS), sorted(set(ALLOWED) - set(RUNS))
