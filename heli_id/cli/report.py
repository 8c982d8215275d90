"""``heli-id report PARAMS.toml... -o LAB.pdf``: one document from several parameter files."""

from __future__ import annotations

import click

from heli_id.cli.common import handle_errors


@click.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(),
              help="The PDF to write (ends in .pdf).")
@click.option("--title", help="The document's title (default: heli-id lab report).")
@handle_errors
def report(files, output, title):
    """Compose parameter files (of one rig, or of several fits and validations) into one PDF
    for a lab report: a contents page, then for every experiment each file records its first
    page (the model, the fit table of every estimation and validation record, the residual
    tests in words, the warnings) and its appendix, rebuilt from the file's provenance; a
    bookmark per part, every page numbered. The figures need the records: they are in each
    fit's own report (--report)."""
    from heli_id import api

    n = api.report(list(files), output, title=title)
    click.echo(f"wrote {output} ({n} part{'s' if n != 1 else ''} from {len(files)} file"
               f"{'s' if len(files) != 1 else ''})")
