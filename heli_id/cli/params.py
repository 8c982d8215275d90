"""``heli-id params merge FILE... -o RIG.toml``."""

from __future__ import annotations

import click

from heli_id.cli.common import SuggestingGroup, handle_errors


@click.group(cls=SuggestingGroup)
def params():
    """Work with parameter files."""


@params.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(),
              help="The merged parameter file.")
@handle_errors
def merge(files, output):
    """Merge parameter files in order (later values win; provenance kept)."""
    from heli_id import api
    from heli_id.io.atomic import check_outputs

    check_outputs([("-o", output)], list(files), {"-o": (".toml",)})
    merged = api.merge_params(list(files))
    merged.to_params(output)
    click.echo(f"merged {len(files)} file(s), {len(merged.params.parameters)} parameters -> "
               f"{output}")
