"""``heli-id demo``: every experiment on the bundled datasets, parameter files and reports
under ``reports/``."""

from __future__ import annotations

import os

import click

from heli_id.cli.common import handle_errors


@click.command()
@click.option("--out", default="reports", show_default=True, type=click.Path(file_okay=False),
              help="Folder for the parameter files and reports.")
@click.option("--data", default=None, type=click.Path(file_okay=False),
              help="Dataset folder (default: datasets/ce150-a, else generated afresh).")
@handle_errors
def demo(out, data):
    """Identify the bundled CE150 rig end to end and write the reports."""
    from heli_id.demo import run_demo

    for line in run_demo(out, data):
        click.echo(line)
