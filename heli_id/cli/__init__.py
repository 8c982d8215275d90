"""The command line: a thin skin over the library.

Each command body calls one library function and turns :class:`heli_id.HeliIdError` into one
line on stderr with exit status 1 (click's usage errors exit 2). Commands and the experiments
under ``fit`` are loaded lazily, so ``heli-id --help`` imports nothing numerical.
"""

from __future__ import annotations

import importlib
import os

# One BLAS thread per process unless the user sets it: the fits' matrices are tall and a few
# columns wide, where OpenBLAS's threads only wait for each other (fit tf on 50 000 samples,
# a busy 2-core machine: 21 s → 10 s wall, CPU 6.5 → 3.0 s); a batch runs processes in
# parallel instead. Set here, before anything imports numpy.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import click  # noqa: E402

from heli_id import __version__  # noqa: E402
from heli_id.cli.common import SuggestingGroup  # noqa: E402

COMMANDS = {
    # name: (module, attribute, short help)
    "fit": ("heli_id.cli.fit", "fit", "Identify parameters with one experiment."),
    "params": ("heli_id.cli.params", "params", "Work with parameter files (merge)."),
    "datasets": ("heli_id.cli.datasets", "datasets", "Generate virtual-rig datasets."),
    "demo": ("heli_id.cli.demo", "demo", "Run every experiment on the bundled datasets."),
    "model": ("heli_id.cli.model", "model", "Linearise a rig's model (CE150 at a setpoint, "
              "Quanser at hover)."),
    "simulate": ("heli_id.cli.validate", "simulate", "Simulate an identified model on inputs, "
                 "or in the loop with a controller."),
    "sampling": ("heli_id.cli.model", "sampling", "Choose the sampling period (manual ch. 4)."),
    "validate": ("heli_id.cli.validate", "validate", "Compare an identified model with a record, "
                 "open or closed loop."),
    "excite": ("heli_id.cli.excite", "excite", "Design PRBS or multisine input signals."),
    "batch": ("heli_id.cli.batch", "batch", "Re-identify a lab's rigs from manifests."),
    "report": ("heli_id.cli.report", "report", "Compose parameter files into one PDF with a "
               "contents page (a lab report)."),
    "convert": ("heli_id.cli.convert", "convert", "Join MATLAB .mat (or CSV, HDF5) logs into one "
                "record."),
}


def dress(cmd: click.Command, path: str) -> click.Command:
    """Plain-text help (from the reST docstring) and the examples of ``heli_id.cli.examples``
    for a command and its subcommands (``path``: ``"model linearize"``)."""
    from heli_id.cli import examples
    from heli_id.cli.help import examples_epilog, plain

    if not getattr(cmd, "_dressed", False):
        cmd.help = plain(cmd.help)
        cmd.epilog = cmd.epilog or examples_epilog(examples.lines(path))
        cmd._dressed = True
        for name, sub in getattr(cmd, "commands", {}).items():
            dress(sub, f"{path} {name}")
    return cmd


class LazyGroup(SuggestingGroup):
    """A group whose subcommands are imported only when used."""

    def __init__(self, *args, lazy: dict[str, tuple[str, str, str]] | None = None, **kw):
        super().__init__(*args, **kw)
        self.lazy = lazy or {}

    def list_commands(self, ctx):
        return sorted(set(super().list_commands(ctx)) | set(self.lazy))

    def get_command(self, ctx, name):
        if name in self.lazy:
            mod, attr, _ = self.lazy[name]
            return dress(getattr(importlib.import_module(mod), attr), name)
        return super().get_command(ctx, name)

    def format_commands(self, ctx, formatter):
        rows = [(n, self.lazy[n][2]) for n in sorted(self.lazy)]
        rows += [(n, c.get_short_help_str()) for n, c in self.commands.items()]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(sorted(rows))


@click.group(cls=LazyGroup, lazy=COMMANDS,
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="heli-id")
def cli():
    """heli-id: system identification for laboratory helicopter rigs (Humusoft CE150, Quanser
    3-DOF helicopter, twin rotor).

    Each experiment is one `heli-id fit NAME` command: it reads logged CSV, HDF5 or MATLAB
    .mat, fits with standard errors, and writes a parameter file (TOML, -o) and a PDF report.
    `heli-id fit --help` lists the experiments by rig; every command's --help ends with
    examples on the bundled data.
    """


dress(cli, "")


def main():  # console-script entry point
    cli(prog_name="heli-id")
