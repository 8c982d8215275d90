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

# one step: (command, the steps whose files it reads)
STEPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "cal": (f"heli-id fit sensor-calibration {C}calibration.csv -o cal.toml", ()),
    "grav": (f"heli-id fit gravity-torque {C}gravity_torque.csv --params cal.toml -o grav.toml",
             ("cal",)),
    "grav_azim": (f"heli-id fit gravity-torque {C}gravity_torque_azim.csv --axis azim "
                  "--params cal.toml -o grav_azim.toml", ("cal",)),
    "motor": (f"heli-id fit motor-static {C}motor_static.csv --params grav.toml -o motor.toml "
              "--report motor.pdf", ("grav",)),
    "motor_phys": (f"heli-id fit motor-static {C}motor_static.csv --model physical "
                   "--params grav.toml -o motor_physical.toml", ("grav",)),
    "motor_side": (f"heli-id fit motor-static {C}motor_static_side.csv --motor side "
                   "--params grav_azim.toml -o motor_side.toml", ("grav_azim",)),
    "body": (f"heli-id fit body-dynamics {C}body_dynamics_03.csv {C}body_dynamics_06.csv "
             f"{C}body_dynamics_09.csv --params motor.toml -o body.toml", ("motor",)),
    "body_azim": (f"heli-id fit body-dynamics {C}body_dynamics_azim.csv --axis azim "
                  "--params motor_side.toml -o body_azim.toml", ("motor_side",)),
    "lag": (f"heli-id fit motor-dynamics {C}motor_dynamics.csv --params body.toml -o lag.toml",
            ("body",)),
    "demo": (DEMO, ()),
    "lag_side": (f"heli-id fit motor-dynamics {C}motor_dynamics_side.csv --motor side "
                 f"--params {RIG} -o lag_side.toml", ("demo",)),
    "cross": (f"heli-id fit cross-coupling {C}cross_coupling.csv --params {RIG} -o cross.toml",
              ("demo",)),
    "gyro": (f"heli-id fit gyro-gain {C}gyro.csv --params {RIG} -o gyro.toml", ("demo",)),
    "arx": (f"heli-id fit arx {C}arx_prbs.csv --input u1 --output y_elev "
            f"--validate {C}arx_prbs_validation.csv -o arx.toml", ()),
    "tf": (f"heli-id fit tf {C}motor_dynamics_side.csv --input u2 --output y_azim --poles 2 "
           "--zeros 0 -o tf.toml", ()),
    "ss": (f"heli-id fit ss {C}arx_prbs.csv --input u1 --output y_elev --order 2:4 "
           f"--validate {C}arx_prbs_validation.csv -o ss.toml", ()),
    "frf": (f"heli-id fit frf {C}arx_prbs.csv --input u1 --output y_elev -o frf.csv", ()),
    "linearize_frf": (f"heli-id model linearize {RIG} --setup azimuth-fixed --u1 0.3862 "
                      "--report lin.pdf --frf frf.csv", ("demo", "frf")),
    "greybox_why": ("# the static experiments measure tau_g, tau_gext: held, as the closed loop "
                    "cannot tell them from a1, b1, I, B (all torques scale together)", ()),
    "greybox": (f"heli-id fit greybox {C}closed_loop_pid.csv --model ce150 --params {RIG} "
                "--fix tau_g --fix tau_gext --fix K_r --fix T0r --fix Tpr -o grey.toml",
                ("demo",)),
    "greybox_flight_why": ("# a closed loop in flight: fitted as 1 s predictions, the encoder "
                           "offset from the rest log", ()),
    "greybox_flight": (f"heli-id fit greybox {Q}flight.csv --model quanser --params "
                       "offset.toml --horizon 1 -o qgrey.toml", ("offset",)),
    "offset": (f"heli-id fit encoder-offset {Q}rest.csv -o offset.toml", ()),
    "hover": (f"heli-id fit hover {Q}hover.csv --params offset.toml -o hover.toml", ("offset",)),
    "static": (f"heli-id fit elevation-static {Q}elev_27.csv {Q}elev_32.csv {Q}elev_37.csv "
               f"{Q}elev_42.csv --params offset.toml -o static.toml", ("offset",)),
    "edyn": (f"heli-id fit elevation-dynamics {Q}elev_27.csv {Q}elev_32.csv {Q}elev_37.csv "
             f"{Q}elev_42.csv --params static.toml -o edyn.toml", ("static",)),
    "flight": (f"heli-id fit flight-dynamics {Q}flight.csv --params hover.toml -o flight.toml",
               ("hover",)),
    "imu": (f"heli-id fit imu-noise {Q}imu_still.csv {Q}imu_running.csv -o imu.toml", ()),
    "kalman": (f"heli-id fit kalman-tune {Q}flight.csv --params {QRIG} -o kalman.toml",
               ("demo",)),
    "com": (f"heli-id fit center-of-mass {T}center_of_mass.csv -o com.toml", ()),
    "pendulum": (f"heli-id fit pendulum-inertia {T}pendulum_1.csv {T}pendulum_2.csv "
                 "-o pendulum.toml", ()),
    "mohr": (f"heli-id fit principal-inertia {T}principal_inertia.csv -o mohr.toml", ()),
    "thrust": (f"heli-id fit thrust-curve {T}thrust_pwm.csv --direction duty -o thrust.toml", ()),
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
    "fit sensor-calibration": ("cal",),
    "fit gravity-torque": ("grav", "grav_azim"),
    "fit motor-static": ("motor", "motor_phys", "motor_side"),
    "fit body-dynamics": ("body", "body_azim"),
    "fit motor-dynamics": ("lag", "lag_side"),
    "fit cross-coupling": ("cross",),
    "fit gyro-gain": ("gyro",),
    "fit encoder-offset": ("offset",),
    "fit hover": ("hover",),
    "fit elevation-static": ("static",),
    "fit elevation-dynamics": ("edyn",),
    "fit flight-dynamics": ("flight",),
    "fit imu-noise": ("imu",),
    "fit kalman-tune": ("kalman",),
    "fit center-of-mass": ("com",),
    "fit pendulum-inertia": ("pendulum",),
    "fit principal-inertia": ("mohr",),
    "fit thrust-curve": ("thrust",),
    "fit arx": ("arx",),
    "fit tf": ("tf",),
    "fit ss": ("ss",),
    "fit frf": ("frf",),
    "fit greybox": ("greybox_why", "greybox", "greybox_flight_why", "greybox_flight"),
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
    "batch": ("batch", "batch_again"),
    "datasets": ("generate",),
    "datasets generate": ("generate",),
    "demo": ("demo",),
}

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
