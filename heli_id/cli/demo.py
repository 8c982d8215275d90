"""``heli-id demo``: every experiment on the bundled datasets, parameter files and reports
under ``reports/``."""

from __future__ import annotations


import click

from heli_id.cli.common import handle_errors


@click.command()
@click.option("--out", default="reports", show_default=True, type=click.Path(file_okay=False),
              help="Folder for the parameter files and reports.")
@click.option("--write-manifests", "manifests_dir", type=click.Path(file_okay=False),
              help="Only write the bundled rigs' batch manifests into this folder (for "
                   "experiments/) and exit.")
@handle_errors
def demo(out, manifests_dir):
    """Identify the bundled rigs (a CE150, a Quanser, the twin rotor's thrust table) end to end
    through the batch runner and write parameter files and reports."""
    from heli_id import api

    if manifests_dir is not None:
        from heli_id.workflows.demo import write_manifests

        for p in write_manifests(manifests_dir, "datasets"):
            click.echo(f"  {p}")
        return
    for line in api.demo(out):
        click.echo(line)
