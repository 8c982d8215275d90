"""``heli-id fit frf``: the command body of an experiment whose output is a table (``-o``
names a CSV, no parameter file; ``--json`` prints ``{"frf": …, "diagnostics": …}``)."""

from __future__ import annotations

import json
import os

import click


def run_table(name, data, *, sets, inits, out_file, report, no_report, as_json, runs, columns,
              var, figures, fig_format, exp_opts, params, rig):
    from heli_id import api
    from heli_id.errors import InputError
    from heli_id.io.atomic import check_outputs
    from heli_id.io.plain import json_safe
    from heli_id.kinds.frf.experiment import json_document
    from heli_id.report.background import drawer
    from heli_id.workflows.runner import refuse_overwriting

    from heli_id.cli.common import command_line, parse_init, parse_pairs

    if report and no_report:
        raise click.UsageError("--report and --no-report exclude each other")
    if out_file and not out_file.lower().endswith(".csv"):
        refuse_overwriting([out_file], list(data))
        raise InputError(f"-o {out_file}: fit {name} writes its frequency response as a CSV "
                         "table: give a name ending in .csv (it writes no parameter file)")
    report_path = None if no_report else (report if report is not None else (
        os.path.splitext(out_file)[0] + ".pdf" if out_file else None))
    check_outputs([("-o", out_file), ("--report", report_path), ("--figures", figures)],
                  list(data) + list(params), {"--report": (".pdf",)}, ("--figures",))
    with drawer(report_path or figures) as draw:
        fit = api.run_fit(name, data, params=params, set=parse_pairs(sets, "--set"),
                          init=parse_init(inits), options=exp_opts, run=list(runs), rig=rig,
                          command=command_line(), outputs=[out_file, report_path],
                          columns=columns, var=var)
        outcome = fit.outcome
        figs = outcome.figures() if (report_path or figures) else []
        if report_path:
            draw.write_report(outcome.document(figs), report_path)
        written_figs = draw.write_figures(figs, figures, name, fig_format) if figures else []
    r = outcome.result
    if out_file:
        fit.to_table(out_file)
    if as_json:
        click.echo(json.dumps(json_safe(json_document(r)), allow_nan=False))
    else:
        d = r.diagnostics
        click.echo(f"{name}: {', '.join(data)}: {d['output']}/{d['input']} by {d['method']}")
        for n in r.notes:
            click.echo(f"  note: {n}")
        written = [p for p in (out_file, report_path) if p] + written_figs
        if written:
            click.echo(f"  wrote {', '.join(written)}")
    for w in r.warnings:
        click.echo(f"heli-id: warning: {w}", err=True)
