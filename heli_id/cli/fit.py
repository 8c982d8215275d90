"""``heli-id fit EXPERIMENT DATA...``: one subcommand per registered experiment, its options
built from the experiment's declarations."""

from __future__ import annotations

import json
import os
import sys

import click

from heli_id import experiments
from heli_id.errors import HeliIdError
from heli_id.io.atomic import check_outputs
from heli_id.cli.common import (LazyHelpCommand, SuggestingGroup, command_line, handle_errors,
                                parse_init, parse_pairs, typed_options)


def shared_options(fn, long_output: bool = True):
    out_flags = ("-o", "--output") if long_output else ("-o",)
    opts = [
        click.argument("data", nargs=-1, required=True, type=click.Path(dir_okay=False)),
        click.option("--params", "params", multiple=True, type=click.Path(dir_okay=False),
                     help="Upstream parameter file (repeatable; later files win)."),
        click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
                     help="Override record metadata (repeatable), e.g. --set delta_m=0.02."),
        click.option("--init", "inits", multiple=True, metavar="KEY=VALUE",
                     help="Starting value for a fitted parameter (repeatable)."),
        click.option(*out_flags, "out_file", type=click.Path(),
                     help="Write the parameter file (identified + upstream used)."),
        click.option("--report", type=click.Path(),
                     help="PDF report path (default: beside -o, same name, .pdf)."),
        click.option("--no-report", is_flag=True, help="Write no report."),
        click.option("--json", "as_json", is_flag=True,
                     help="Print one JSON object to stdout and nothing else."),
        click.option("--run", "runs", multiple=True, metavar="NAME",
                     help="HDF5 run (group) to read (repeatable: several runs, in order)."),
        click.option("--columns", metavar="A,B,…",
                     help="MATLAB .mat logs: names of the matrix's rows (time first) or of the "
                          "structure's signals.values columns, '-' skips one, units in "
                          "brackets ('t,elev [deg],-,u1')."),
        click.option("--var", metavar="NAME", help="MATLAB .mat logs: the variable holding the "
                                                   "log, when several could."),
        click.option("--rig", help="Rig id (default: metadata 'rig' or the --params files)."),
        click.option("--figures", type=click.Path(file_okay=False),
                     help="Also write each figure on its own into this folder."),
        click.option("--format", "fig_format", default="pdf", show_default=True,
                     type=click.Choice(["pdf", "png", "svg", "pgf"]),
                     help="Format of --figures."),
    ]
    for o in reversed(opts):
        fn = o(fn)
    return fn


def _option_decorator(opt):
    flag = "--" + opt.name.replace("_", "-")
    if opt.multiple:                     # a list for the library (--validate A --validate B)
        return click.option(flag, opt.name, multiple=True, type=opt.type,
                            callback=lambda ctx, param, v: list(v) or None,
                            help=opt.help + " [repeatable]")
    if opt.repeatable:          # --input u1 --input u2 (joined for the library)
        return click.option(flag, opt.name, multiple=True, help=opt.help + " [repeatable; "
                            f"default {opt.default}]")
    kw = dict(default=opt.default, show_default=opt.default is not None, help=opt.help)
    if opt.choices:
        kw["type"] = click.Choice(opt.choices)
    elif opt.type is bool:
        return click.option(flag + "/--no-" + opt.name.replace("_", "-"), opt.name, **kw)
    else:
        kw["type"] = opt.type
    return click.option(flag, opt.name, **kw)


def fit_lines(diags) -> list[str]:
    """The fit % lines of a result (simulation or prediction, estimation and validation)."""
    out = []
    kind = diags.get("fit_percent_kind")
    for key, what in (("fit_percent", f"fit ({kind})" if kind else "fit"),
                      ("fit_percent_simulation", "fit (simulation)")):
        v = diags.get(key)
        if isinstance(v, dict):
            v = ", ".join(f"{k} {x:.2f} %" for k, x in v.items() if isinstance(x, (int, float)))
        elif isinstance(v, (int, float)):
            v = f"{v:.2f} %"
        else:
            continue
        out.append(f"  {what}: {v}")
    if isinstance(diags.get("validation"), list):
        from heli_id.solvers.validation_records import ValidationRecord

        out += ["  " + ValidationRecord.from_json(v).text() for v in diags["validation"]]
    return out


def _keys(keys) -> str:
    return ", ".join(keys) if keys else "nothing"


def needs_help(exp) -> str:
    """What an experiment reads from --params and what it gives, for each choice of its
    options that changes either (a \\b block, one line each)."""
    from heli_id.experiments.base import needs_list

    rows = []
    for flag, opts in experiments.variants(exp):
        needs, uses = tuple(exp.needs(opts)), tuple(exp.uses(opts))
        gives = [f"{p.key} [{p.unit}]" if p.unit not in ("", "1") else p.key
                 for p in exp.gives(opts)]
        key = (needs, uses, tuple(gives))
        if rows and any(key == r[1] for r in rows):
            continue
        head = f"With {flag}: needs" if flag else "Needs (--params):"
        text = (f"{head} {needs_list(needs) if needs else 'nothing'}"
                + (f"; reads when present: {_keys(uses)}" if uses else "")
                + (f". Gives: {', '.join(gives)}" if gives else "") + ".")
        rows.append((text, key))
    from heli_id.cli.help import wrapped_block

    return wrapped_block([r[0] for r in rows])


def _draw(draw, outcome, report_path, figures, name: str, fig_format: str) -> list[str]:
    """Write the report and the stand-alone figures; the figure files written."""
    if not (report_path or figures):
        return []
    figs = outcome.figures()             # the deferred ones (cost profiles) computed once
    if report_path:
        draw.write_report(outcome.document(figs), report_path)
    return draw.write_figures(figs, figures, name, fig_format) if figures else []


def make_command(name: str) -> click.Command:
    exp = experiments.get(name)

    def make_help():
        from heli_id.cli import examples
        from heli_id.cli.help import examples_epilog, plain

        doc = plain(sys.modules[type(exp).__module__].__doc__ or exp.summary) + "\n\n" + \
            needs_help(exp)
        return doc, examples_epilog(examples.lines(f"fit {name}"))

    @handle_errors
    def body(data, params, sets, inits, out_file, report, no_report, as_json, runs, columns,
             var, rig, figures, fig_format, **exp_opts):
        output = out_file
        from heli_id.api import run_fit
        from heli_id.workflows.runner import json_document

        for k in {o.name for o in exp.all_options() if o.repeatable} & set(exp_opts):
            exp_opts[k] = list(exp_opts[k]) or None       # repeated: a list, end to end
        exp_opts = {k: v for k, v in exp_opts.items() if v is not None}
        if typed_options(fig_format=fig_format)["fig_format"] and not figures:
            raise HeliIdError(f"--format {fig_format}: the format of the figures --figures DIR "
                              "writes; give --figures DIR too (the report is always a PDF)")

        if getattr(exp, "csv_output", False):          # fit frf: a table, no parameter file
            from heli_id.cli.frf import run_table

            return run_table(name, data, sets=sets, inits=inits, out_file=output,
                             report=report, no_report=no_report, as_json=as_json, runs=runs,
                             columns=columns, var=var, figures=figures, fig_format=fig_format,
                             exp_opts=exp_opts, params=params, rig=rig)
        if report and no_report:
            raise click.UsageError("--report and --no-report exclude each other")
        if output and not output.lower().endswith(".toml"):
            from heli_id.errors import InputError
            from heli_id.workflows.runner import refuse_overwriting

            refuse_overwriting([output], list(data) + list(params))   # the worse mistake first
            raise InputError(f"-o {output}: the parameter file is TOML: give a name ending in "
                             ".toml" + (" (-o and --output name the parameter file here; the "
                                        "signals fitted are the model's OUTPUTS)"
                                        if long_output else ""))
        report_path = None if no_report else (report if report is not None else (
            os.path.splitext(output)[0] + ".pdf" if output else None))
        check_outputs([("-o", output), ("--report", report_path), ("--figures", figures)],
                      list(data) + list(params), {"--report": (".pdf",)}, ("--figures",))
        from heli_id.report.background import drawer

        with drawer(report_path or figures) as draw:     # matplotlib loads while the fit runs
            outcome = run_fit(name, data, params=params, set=parse_pairs(sets, "--set"),
                              init=parse_init(inits), options=exp_opts, run=list(runs),
                              rig=rig, command=command_line(), outputs=[output, report_path],
                              columns=columns, var=var).outcome
            written_figures = _draw(draw, outcome, report_path, figures, name, fig_format)
        if output:
            outcome.params.write(output)
        if as_json:
            click.echo(json.dumps(json_document(outcome), allow_nan=False))
        else:
            _echo_outcome(name, outcome, data, [p for p in (output, report_path) if p]
                          + written_figures)
        for w in outcome.result.warnings:
            click.echo(f"heli-id: warning: {w}", err=True)

    long_output = "output" not in {o.name for o in exp.all_options()}
    cmd = LazyHelpCommand(name, callback=body, make_help=make_help,
                          short_help=experiments.summary(name))
    # options in the order of the decorators, then the experiment's own; an experiment with
    # an option named "output" (arx: the output signal) keeps -o alone for the parameter file
    cmd.params = list(reversed(shared_options(lambda **kw: None, long_output).__click_params__))
    for opt in exp.all_options():
        cmd.params.extend(_option_decorator(opt)(lambda **kw: None).__click_params__)
    return cmd


def _echo_outcome(name: str, outcome, data, written: list[str]) -> None:
    """A fit's terminal summary: values rounded to their errors (the files keep them all),
    the model as written (a transfer function, poles, static gains), the fit lines, the
    residual tests in words, the notes and what was written."""
    from heli_id.report.document import parameter_status, value_text
    from heli_id.report.summary import terminal_lines

    r = outcome.result
    model, verdicts = terminal_lines(outcome.summary())
    click.echo(f"{name}: " + (f"rig {outcome.params.rig_id}" if outcome.params.rig_id
                              else ", ".join(data)))
    for k, p in r.parameters.items():
        status = parameter_status(p)
        unit = "" if p.unit in ("", "1") else f" {p.unit}"
        click.echo(f"  {k:>10} = " + (f"{p.value:.6g}{unit} ({status})" if status
                                      else value_text(p, minus="-")))
    for line in model + fit_lines(r.diagnostics) + verdicts:
        click.echo(line)
    for n in r.notes:
        click.echo(f"  note: {n}")
    if written:
        click.echo(f"  wrote {', '.join(written)}")


class ExperimentGroup(SuggestingGroup):
    def list_commands(self, ctx):
        return experiments.names()

    def get_command(self, ctx, name):
        if name not in experiments.REGISTRY:
            return None
        return make_command(name)

    def format_commands(self, ctx, formatter):
        for rig, names in experiments.by_rig().items():
            with formatter.section(f"Experiments: {experiments.RIGS[rig]}"):
                formatter.write_dl([(n, experiments.summary(n)) for n in names])


@click.group(cls=ExperimentGroup)
def fit():
    """Identify parameters with one experiment: heli-id fit EXPERIMENT DATA... [options].

    Reads CSV, HDF5 or MATLAB .mat logs, fits with standard errors, writes the parameter file
    (-o) and a PDF report. Exit status: 0 success, 1 refused input or failed fit, 2 usage.
    """
