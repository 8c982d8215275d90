"""Every command's examples, on the bundled data (shown after the options of its ``--help``).

Run from the top folder of a clone. An example that needs the parameters of earlier
experiments shows the chain that makes them, or reads the rig files ``heli-id demo`` writes
into ``reports/`` when the chain is long. ``tests/test_help.py`` runs every example here, in
order, on the bundled data: an example that stops working fails the suite.

Lines starting with ``#`` are comments: shown, not run.
"""

from __future__ import annotations

C = "datasets/ce150-a/"
Q = "datasets/quanser-a/"
T = "datasets/twin-rotor/"
RIG = "reports/ce150-a/params.toml"        # written by `heli-id demo`
QRIG = "reports/quanser-a/params.toml"
DEMO = "heli-id demo    # once: identifies the bundled rigs into reports/"

# one step: (command, the steps whose files it reads); the experiments' own steps are
# declared by each experiment (``examples``, read with the registry) and joined in below
STEPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "demo": (DEMO, ()),
    "linearize_frf": (f"heli-id model linearize {RIG} --setup azimuth-fixed --u1 0.3862 "
                      "--report lin.pdf --frf frf.csv", ("demo", "frf")),
    "merge": (f"heli-id params merge {RIG} grav.toml -o rig.toml", ("demo", "grav")),
    "linearize": (f"heli-id model linearize {RIG} --elev 0.5", ("demo",)),
    "linearize_json": (f"heli-id model linearize {RIG} --u1 0.4 --json -o linear.mat", ("demo",)),
    "linearize_q": (f"heli-id model linearize {QRIG}", ("demo",)),
    "sampling": (f"heli-id sampling {RIG} --report sampling.pdf", ("demo",)),
    "prbs": ("heli-id excite prbs --amplitude 0.2 --offset 0.4 --duration 60 --clock 0.2 "
             "-o prbs.csv --report prbs.pdf", ()),
    "multisine": ("heli-id excite multisine --amplitude 0.2 --offset 0.4 --duration 60 "
                  "--f-min 0.02 --f-max 2 -o multisine.csv", ()),
    "simulate": (f"heli-id simulate {RIG} prbs.csv --setup azimuth-fixed -o sim.csv",
                 ("demo", "prbs")),
    "simulate_loop": (f"heli-id simulate {RIG} {C}closed_loop_pid.csv --controller {C}pid.toml "
                      "-o loop.csv", ("demo",)),
    "simulate_model": (f"heli-id simulate grey.toml {C}closed_loop_pid.csv --model ce150 "
                       "-o grey_sim.csv", ("greybox",)),
    "validate": (f"heli-id validate {RIG} {C}arx_prbs_validation.csv", ("demo",)),
    "validate_loop": (f"heli-id validate {RIG} {C}closed_loop_pid.csv --controller {C}pid.toml "
                      "--linear --report loop.pdf", ("demo",)),
    "validate_model": (f"heli-id validate grey.toml {C}closed_loop_pid.csv --model ce150 "
                       "--report grey_check.pdf", ("greybox",)),
    "report": (f"heli-id report {RIG} grav.toml -o lab.pdf", ("demo", "grav")),
    "convert": (f"heli-id convert {C}arx_prbs.csv -o arx_prbs.h5", ()),
    "convert_quarc": ("# QUARC writes one .mat per scope; two scopes' logs joined:", ()),
    "convert_quarc2": ("#   heli-id convert volts.mat:t,v_pitch theta.mat:t,-,-,pitch "
                       "-o pitch.csv", ()),
    "batch": ("heli-id batch experiments/quanser-a.toml experiments/twin-rotor.toml --jobs 2 "
              "--out batch", ()),
    "batch_again": ("heli-id batch experiments/quanser-a.toml --out batch --baseline batch "
                    "# unchanged runs reused, drift marked", ("batch",)),
    "generate": ("heli-id datasets generate --rig quanser --seed 3 --out generated/quanser-c",
                 ()),
    "fit_help": ("heli-id fit motor-static --help", ()),
}

# command path -> the steps it shows (the chain before each is shown too, when short)
COMMANDS: dict[str, tuple[str, ...]] = {
    "": ("demo", "cal", "fit_help"),
    "fit": ("cal", "grav", "fit_help"),
    "params": ("merge",),
    "params merge": ("merge",),
    "model": ("linearize", "linearize_q"),
    "model linearize": ("linearize", "linearize_json", "linearize_frf", "linearize_q"),
    "sampling": ("sampling",),
    "excite": ("prbs", "multisine"),
    "excite prbs": ("prbs",),
    "excite multisine": ("multisine",),
    "simulate": ("simulate", "simulate_loop", "simulate_model"),
    "validate": ("validate", "validate_loop", "validate_model"),
    "convert": ("convert", "convert_quarc", "convert_quarc2"),
    "report": ("report",),
    "batch": ("batch", "batch_again"),
    "datasets": ("generate",),
    "datasets generate": ("generate",),
    "demo": ("demo",),
}

def _experiment_steps() -> None:
    """Join every experiment's declared examples into STEPS and COMMANDS ("fit NAME"), its
    placeholders filled in; ``fit NAME`` entries in the registry's order."""
    from heli_id import experiments

    where = {"C": C, "Q": Q, "T": T, "RIG": RIG, "QRIG": QRIG}
    fits = {}
    for name, steps in experiments.EXAMPLES.items():
        for step, (command, needs) in steps.items():
            STEPS[step] = (command.format(**where), tuple(needs))
        fits[f"fit {name}"] = tuple(steps)
    order = list(COMMANDS.items())          # the fit commands right after "fit"
    at = [k for k, _ in order].index("fit") + 1
    COMMANDS.clear()
    COMMANDS.update(order[:at] + list(fits.items()) + order[at:])


_experiment_steps()

SHOWN_CHAIN = 4       # longer chains are left to `heli-id demo` (and said)


def chain(step: str) -> list[str]:
    """The steps ``step`` needs, in order, then ``step`` itself."""
    out: list[str] = []

    def visit(s):
        for d in STEPS[s][1]:
            visit(d)
        if s not in out:
            out.append(s)
    visit(step)
    return out


def lines(path: str) -> list[str]:
    """The example lines of one command path (``"fit motor-static"``)."""
    shown: list[str] = []
    for step in COMMANDS.get(path, ()):
        for s in chain(step):
            text = STEPS[s][0]
            if text not in shown:
                shown.append(text)
    return shown


def runnable() -> list[str]:
    """Every example command, each after the steps it needs (what the test runs)."""
    order: list[str] = []
    for steps in COMMANDS.values():
        for step in steps:
            for s in chain(step):
                if s not in order:
                    order.append(s)
    return [STEPS[s][0] for s in order if not STEPS[s][0].startswith("#")]
