"""``heli-id simulate`` and ``heli-id validate``: the identified models on a file, open loop or
in the loop with a controller file."""

from __future__ import annotations

import json

import click

from heli_id.cli.common import TYPICAL_HINT, command_line, handle_errors, note_typical, \
    typed_options


def data_options(fn):
    for o in reversed([
        click.option("--columns", metavar="A,B,…",
                     help="MATLAB .mat logs: names of the matrix's rows or the structure's "
                          "columns."),
        click.option("--var", metavar="NAME", help="MATLAB .mat logs: the variable to read."),
        click.option("--typical", is_flag=True,
                     help="Fill CE150 parameters the file lacks with the manual's typical "
                          "values (and say so)."),
    ]):
        fn = o(fn)
    return fn


MODEL_HELP = ("A model file (Python, see fit greybox) or a bundled model (ce150, quanser, "
              "quanser-laas), with the values of RIG (a fit greybox -o file).")


@click.command()
@click.argument("rig", type=click.Path(dir_okay=False))
@click.argument("inputs", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(),
              help="CSV of the simulated outputs (and inputs, states).")
@click.option("--controller", type=click.Path(dir_okay=False),
              help="A controller file (TOML, [[loop]] tables): simulate the closed loop on the "
                   "references in INPUTS.")
@click.option("--model", "model", help=MODEL_HELP)
@click.option("--resample", is_flag=True,
              help="Put the file on the controller's sample time (linear interpolation).")
@click.option("--setup", default="standard", show_default=True,
              type=click.Choice(["standard", "azimuth-fixed", "elevation-fixed"]),
              help="CE150 configuration of an open-loop simulation (rig files).")
@click.option("--noise", is_flag=True,
              help="Add the sensor model (noise, encoder quantisation; rig files).")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of --noise.")
@click.option("--from-equilibrium", is_flag=True,
              help="Start at the equilibrium of the first input sample (default: at rest; "
                   "rig files).")
@data_options
@handle_errors
def simulate(rig, inputs, output, controller, model, resample, setup, noise, seed,
             from_equilibrium, columns, var, typical):
    """Simulate the identified model on a file of inputs (t, u1[, u2]; a model kind's file or
    --model: the model's inputs, from rest), or with --controller the closed loop on a file of
    references. Every column of the CSV is headed NAME [UNIT]."""
    from heli_id import api
    from heli_id.io.atomic import check_outputs

    check_outputs([("-o", output)], [rig, inputs] + [p for p in (controller, model) if p],
                  {"-o": (".csv",)})
    given = typed_options(setup=setup, noise=noise, seed=seed,
                          from_equilibrium=from_equilibrium, typical=typical)
    out = api.simulate(rig, inputs, controller=controller, model=model, resample=resample,
                       columns=columns, var=var, typical_hint=TYPICAL_HINT, **given)
    if typical and not controller and not model:
        from heli_id.models.rig import load_rig

        note_typical(load_rig(rig, setup, typical, TYPICAL_HINT))
    out.to_csv(output)
    click.echo(f"wrote {output} ({len(next(iter(out.columns.values())))} samples)")


@click.command()
@click.argument("rig", type=click.Path(dir_okay=False))
@click.argument("data", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--controller", type=click.Path(dir_okay=False),
              help="The log's controller file (TOML): compare in closed loop, driven by the "
                   "logged references (manual 3.11.2).")
@click.option("--linear", is_flag=True,
              help="Closed loop: also the model linearised at the log's mean operating point.")
@click.option("--model", "model", help=MODEL_HELP)
@click.option("--x0", default=None, type=click.Choice(["estimate", "fit", "zero", "data"]),
              help="Open loop: the initial state of each simulation: estimated on the record, "
                   "the fit's own ([matrices.x0] of the file), zero (rest), or data (measured "
                   "states at their first values, the rest estimated: grey-box, the CE150 "
                   "model's angles; ARX: the record's first samples). Default: as the file's "
                   "fit took it (the CE150 model's: estimated).")
@click.option("--t-start", type=float, help="Use only samples with t >= T_START [s]. "
              "Default (with --t-end): a model fit's file, the window it was fitted on, as "
              "fit --validate scores a record; a rig's file, the whole record.")
@click.option("--t-end", type=float, help="Use only samples with t <= T_END [s].")
@click.option("--compare", "compare", multiple=True, type=click.Path(dir_okay=False),
              help="Closed loop: also this fit tf or fit arx parameter file (repeatable).")
@click.option("--resample", is_flag=True,
              help="Put the log on the controller's sample time (linear interpolation).")
@click.option("--setup", default="auto", show_default=True,
              type=click.Choice(["auto", "standard", "azimuth-fixed", "elevation-fixed"]),
              help="CE150 configuration (auto: from the outputs the record holds).")
@click.option("--report", type=click.Path(), help="PDF with the comparison plots.")
@click.option("--no-report", is_flag=True, help="Write no report.")
@click.option("--json", "as_json", is_flag=True, help="Print the diagnostics as one JSON object.")
@data_options
@handle_errors
def validate(rig, data, controller, linear, model, x0, t_start, t_end, compare, resample, setup,
             report, no_report, as_json, columns, var, typical):
    """Compare a model with records it was not fitted to (MATLAB compare): the parameter file
    of any model kind (a rig's merged file, fit tf, arx, greybox, ss) simulated open loop on
    each LOG's inputs, or with --controller in the loop with the log's controller; fit % and
    RMSE per output and record, residual tests, plots."""
    from heli_id.io.atomic import check_outputs

    if report and no_report:
        raise click.UsageError("--report and --no-report exclude each other")
    check_outputs([("--report", report)],
                  [rig, *data, *compare] + [p for p in (controller, model) if p],
                  {"--report": (".pdf",)})
    if x0 and controller:
        raise click.UsageError("--x0 is for open loop (in the loop the model starts settled at "
                               "the log's first sample)")
    if (linear or compare) and not controller:
        raise click.UsageError("--linear and --compare compare closed loops: give --controller")
    if controller and len(data) > 1:
        raise click.UsageError("--controller compares one log in the loop: give one LOG")
    from heli_id import api
    from heli_id.report.background import drawer

    with drawer(report) as draw:     # matplotlib loads while the model runs
        out = api.validate(rig, list(data), controller=controller, linear=linear, model=model,
                           x0=x0, t_start=t_start, t_end=t_end, compare=compare,
                           resample=resample, columns=columns, var=var,
                           **typed_options(setup=setup, typical=typical), command=command_line(),
                           typical_hint=TYPICAL_HINT).validation
        if report:
            draw.write_report(out.document(), report)
    _print(out, as_json, report)


def _print(out, as_json: bool, report) -> None:
    d = out.diagnostics
    if as_json:
        click.echo(json.dumps({"experiment": "validate", "diagnostics": d}, allow_nan=False))
    elif out.closed_loop:
        for model, fits in out.closed_loop.items():
            click.echo(f"  {model}: " + ", ".join(f"{k} fit {v:.2f} %" for k, v in fits.items())
                       + " (closed loop)")
    else:
        from heli_id.solvers.validation_records import validation_lines

        for line in validation_lines(d.get("validation") or []):
            click.echo(f"  {line}")
    if not as_json:
        for n in out.notes:
            click.echo(f"  note: {n}")
    if report and not as_json:
        click.echo(f"  wrote {report}")
    for w in out.warnings:
        click.echo(f"heli-id: warning: {w}", err=True)
