"""``heli-id excite prbs|multisine``: identification input signals as CSV."""

from __future__ import annotations

import click

from heli_id.cli.common import SuggestingGroup, command_line, handle_errors


def common(fn):
    for o in reversed([
        click.option("--amplitude", type=float, required=True, help="Amplitude about the offset [MU]."),
        click.option("--offset", type=float, default=0.0, show_default=True,
                     help="Setpoint the signal varies about [MU]."),
        click.option("--duration", type=float, required=True, help="Length [s]."),
        click.option("--dt", type=float, default=0.01, show_default=True, help="Sample time [s]."),
        click.option("--column", default="u1", show_default=True, help="Name of the signal column."),
        click.option("-o", "--output", required=True, type=click.Path(),
                     help="CSV to write (t and the signal)."),
        click.option("--report", type=click.Path(),
                     help="PDF with the signal and its spectrum."),
    ]):
        fn = o(fn)
    return fn


@click.group(cls=SuggestingGroup)
def excite():
    """Input signals to drive a rig for identification."""


def _write(signal, output, report) -> None:
    import numpy as np

    from heli_id.io.atomic import check_outputs

    check_outputs([("-o", output), ("--report", report)],
                  suffixes={"-o": (".csv",), "--report": (".pdf",)})
    if np.any(np.abs(signal.u) > 1 + 1e-12) and signal.column in ("u1", "u2"):
        click.echo("heli-id: warning: the signal exceeds the ±1 MU saturation", err=True)
    signal.to_csv(output)
    if report:
        signal.report(report, command_line())
    click.echo(f"wrote {', '.join(p for p in (output, report) if p)} ({signal.t.size} samples)")


@excite.command()
@common
@click.option("--clock", type=float, required=True, help="Clock period: time per bit [s].")
@click.option("--bits", type=int, default=None, help="Shift-register length (default: enough "
              "for one period to cover the duration).")
@click.option("--seed", type=int, default=1, show_default=True, help="Initial register state.")
@handle_errors
def prbs(amplitude, offset, duration, dt, column, output, report, clock, bits, seed):
    """Maximum-length pseudo-random binary sequence (flat spectrum up to ~0.44/clock Hz)."""
    from heli_id import api

    _write(api.excite("prbs", duration=duration, dt=dt, amplitude=amplitude, offset=offset,
                      column=column, clock=clock, bits=bits, seed=seed), output, report)


@excite.command()
@common
@click.option("--f-min", type=float, required=True, help="Lowest frequency [Hz].")
@click.option("--f-max", type=float, required=True, help="Highest frequency [Hz].")
@click.option("--period", type=float, default=None, help="Period of the multisine [s], a whole "
              "number of samples (default: the duration).")
@click.option("--odd", is_flag=True, help="Odd harmonics only: a rig's even-order distortions "
              "then fall between the excited lines.")
@handle_errors
def multisine(amplitude, offset, duration, dt, column, output, report, f_min, f_max, period,
              odd):
    """Schroeder-phased multisine over a frequency band (low crest factor). The CSV's
    metadata carry its ``period`` [s]: ``fit frf`` averages over the periods."""
    from heli_id import api

    sig = api.excite("multisine", duration=duration, dt=dt, amplitude=amplitude, offset=offset,
                     column=column, f_min=f_min, f_max=f_max, period=period, odd=odd)
    periods = duration / sig.meta["period"]
    if abs(periods - round(periods)) > 1e-9 * max(periods, 1):
        click.echo(f"heli-id: warning: the duration holds {periods:.3g} periods: fit frf "
                   "averages over whole periods only", err=True)
    _write(sig, output, report)
