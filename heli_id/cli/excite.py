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
        click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
                     help="CSV to write (t and the signal)."),
        click.option("--report", type=click.Path(dir_okay=False),
                     help="PDF with the signal and its spectrum."),
    ]):
        fn = o(fn)
    return fn


@click.group(cls=SuggestingGroup)
def excite():
    """Input signals to drive a rig for identification."""


def _check(output, report, command: str, **options) -> None:
    from heli_id.io.atomic import check_outputs
    from heli_id.simulation.excitation import check_signal

    check_signal(command, **options)
    check_outputs([("-o", output), ("--report", report)],
                  suffixes={"-o": (".csv",), "--report": (".pdf",)})


def _write(t, u, column, output, report, meta, kind):
    import numpy as np

    from heli_id.io.csv import write_csv

    if np.any(np.abs(u) > 1 + 1e-12) and column in ("u1", "u2"):
        click.echo("heli-id: warning: the signal exceeds the ±1 MU saturation", err=True)
    write_csv(output, {"t": t, column: u}, meta)
    written = [output]
    if report:
        from heli_id.simulation.excitation import signal_document
        from heli_id.report import write_report

        write_report(signal_document(t, u, column, kind, meta, command_line()), report)
        written.append(report)
    click.echo(f"wrote {', '.join(written)} ({t.size} samples)")


@excite.command()
@common
@click.option("--clock", type=float, required=True, help="Clock period: time per bit [s].")
@click.option("--bits", type=int, default=None, help="Shift-register length (default: enough "
              "for one period to cover the duration).")
@click.option("--seed", type=int, default=1, show_default=True, help="Initial register state.")
@handle_errors
def prbs(amplitude, offset, duration, dt, column, output, report, clock, bits, seed):
    """Maximum-length pseudo-random binary sequence (flat spectrum up to ~0.44/clock Hz)."""
    from heli_id.simulation.excitation import prbs as make

    _check(output, report, "excite prbs", duration=duration, dt=dt, amplitude=amplitude,
           offset=offset, column=column, clock=clock)
    t, u = make(duration, dt, clock, amplitude, offset, bits=bits, seed=seed)
    _write(t, u, column, output, report, {"signal": "prbs", "clock": clock, "amplitude": amplitude,
                                          "offset": offset, "seed": seed}, "prbs")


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
    from heli_id.simulation.excitation import multisine as make

    _check(output, report, "excite multisine", duration=duration, dt=dt, amplitude=amplitude,
           offset=offset, column=column, f_min=f_min, f_max=f_max, period=period)
    period = duration if period is None else period
    t, u = make(duration, dt, f_min, f_max, amplitude, offset, period, odd)
    periods = duration / period
    if abs(periods - round(periods)) > 1e-9 * max(periods, 1):
        click.echo(f"heli-id: warning: the duration holds {periods:.3g} periods: fit frf "
                   "averages over whole periods only", err=True)
    _write(t, u, column, output, report, {"signal": "multisine", "f_min": f_min, "f_max": f_max,
                                          "amplitude": amplitude, "offset": offset,
                                          "period": period, "odd": odd}, "multisine")
