"""``heli-id datasets generate``: virtual-rig logs with their truth."""

from __future__ import annotations

import click

from heli_id.cli.common import SuggestingGroup, handle_errors


@click.group(cls=SuggestingGroup)
def datasets():
    """Virtual-rig datasets."""


@datasets.command()
@click.option("--rig", "kind", default="ce150", show_default=True,
              type=click.Choice(["ce150", "quanser", "twin-rotor", "hw"]),
              help="Kind of rig to simulate (hw: a propeller axis with a dead band and stops, "
                   "for fit hw).")
@click.option("--seed", default=1, show_default=True, type=int, help="Draw of the rig and noise.")
@click.option("--id", "rig_id", default=None, help="Rig id (default: KIND-seedN).")
@click.option("--out", default="datasets/generated", show_default=True,
              type=click.Path(file_okay=False), help="Folder to write.")
@handle_errors
def generate(kind, seed, rig_id, out):
    """Write a full set of experiment logs for a rig drawn around the typical values, with
    the truth as truth.toml (the twin rotor: its arm's characterisation, beside the paper's
    real thrust table)."""
    import importlib

    from heli_id.io.atomic import refuse_empty

    refuse_empty(out, "--out")
    rig = importlib.import_module("heli_id.kinds.hw.virtual" if kind == "hw" else
                                  f"heli_id.virtual.{kind.replace('-', '_')}")

    files = rig.generate(out, seed=seed, rig_id=rig_id)
    for name in files:
        click.echo(f"  {files[name]}")
