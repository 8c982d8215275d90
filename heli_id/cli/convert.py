"""``heli-id convert FILE[:COLUMNS]... -o OUT.csv|OUT.h5``: MATLAB (and other) logs joined."""

from __future__ import annotations

import click

from heli_id.cli.common import handle_errors, parse_pairs


@click.command()
@click.argument("sources", nargs=-1, required=True, metavar="FILE[:COLUMNS]...")
@click.option("-o", "--output", required=True, type=click.Path(),
              help="The joined record: .csv or .h5.")
@click.option("--var", metavar="NAME", help="The variable holding the log in every .mat file.")
@click.option("--resample", type=float, metavar="TS",
              help="Put logs on different time grids onto one of sample time TS [s] (linear "
                   "interpolation; at most 10× the samples of the longest log); without it they "
                   "must share their time vector.")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Metadata to add (repeatable), e.g. --set rig=aero-1.")
@click.option("--run", metavar="NAME",
              help="HDF5 run (group) to read from every HDF5 file holding several runs.")
@handle_errors
def convert(sources, output, var, resample, sets, run):
    """Join logs that share a time vector into one record (CSV or HDF5)."""
    from heli_id import api
    from heli_id.io.atomic import check_outputs
    from heli_id.io.convert import parse_source

    check_outputs([("-o", output)], [parse_source(s)[0] for s in sources],
                  {"-o": (".csv", ".h5", ".hdf5")})
    joined = api.convert(list(sources), resample=resample, var=var,
                         set=parse_pairs(sets, "--set"), run=run)
    joined.write(output)
    cols, dropped = joined.columns, joined.left_out
    n = len(next(iter(cols.values())))
    click.echo(f"wrote {output}: {n} samples, columns {', '.join(cols)} (from "
               f"{', '.join(r.meta.get('mat_layout', r.path) for r in joined.records)})")
    if dropped:
        click.echo(f"heli-id: warning: left out of {output}: {'; '.join(dropped)}", err=True)
