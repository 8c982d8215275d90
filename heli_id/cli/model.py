"""``heli-id model linearize``, ``heli-id simulate`` and ``heli-id sampling``: the model
builders over a merged parameter file."""

from __future__ import annotations

import json

import click

from heli_id.cli.common import (TYPICAL_HINT, SuggestingGroup, command_line, handle_errors,
                                note_typical, typed_options)


def model_options(fn):
    for o in reversed([
        click.option("--setup", default="standard", show_default=True,
                     type=click.Choice(["standard", "azimuth-fixed", "elevation-fixed"]),
                     help="Configuration: free standard position, azimuth fixed, or elevation "
                          "fixed with the azimuth axis inclined."),
        click.option("--typical", is_flag=True,
                     help="Fill parameters the file lacks with the manual's typical values."),
    ]):
        fn = o(fn)
    return fn


def setpoint_options(fn):
    for o in reversed([
        click.option("--elev", type=float, help="Setpoint elevation [rad]."),
        click.option("--u1", type=float, help="Setpoint main-motor command [MU] "
                     "(default 0.5 when neither is given)."),
    ]):
        fn = o(fn)
    return fn


@click.group(cls=SuggestingGroup)
def model():
    """A rig's model built from a merged parameter file: the CE150 linearised at a setpoint,
    the Quanser 3-DOF helicopter at hover (K1, K2, K3 form)."""


@model.command()
@click.argument("rig", type=click.Path(dir_okay=False))
@setpoint_options
@model_options
@click.option("--json", "as_json", is_flag=True, help="Print the linear model as one JSON object.")
@click.option("-o", "--output", type=click.Path(),
              help="Also write the linear model as a MATLAB .mat file.")
@click.option("--report", type=click.Path(),
              help="PDF with the Bode plot of every channel (CE150).")
@click.option("--frf", "frf_path", type=click.Path(dir_okay=False),
              help="A measured frequency response (the CSV of fit frf): its channel drawn "
                   "against the linearisation in the --report.")
@handle_errors
def linearize(rig, elev, u1, setup, typical, as_json, output, report, frf_path):
    """Equilibrium, exact-Jacobian linearisation (A, B, C, D), the 2×2 transfer matrix, poles,
    zeros, static gains and the relative size of the couplings (CE150); for a Quanser parameter
    file, the linearisation at hover in the K1, K2, K3 form."""
    from heli_id import api
    from heli_id.io.atomic import check_outputs
    from heli_id.models.rig import rig_kind
    from heli_id.workflows.runner import json_safe

    if elev is not None and u1 is not None:
        raise click.UsageError("give --elev or --u1, not both")
    check_outputs([("-o", output)], [rig], {"-o": (".mat",)})
    if rig_kind(rig) == "quanser":
        if elev is not None or u1 is not None:
            raise click.UsageError("the Quanser helicopter is linearised at hover "
                                   "(no --elev or --u1)")
        named = [f"--{k}" for k, v in typed_options(setup=setup, typical=typical).items()
                 if v is not None]
        if named:
            raise click.UsageError(f"{', '.join(named)}: the CE150 model's; the Quanser "
                                   "helicopter is linearised at hover with the file's values")
        if report or frf_path:
            raise click.UsageError("--report and --frf draw the CE150's channels; the Quanser "
                                   "linearisation has no report yet")
        lin = api.linearize(rig)
        res = lin.data
        if output:
            lin.to_mat(output)
        if as_json:
            click.echo(json.dumps(json_safe(res), allow_nan=False))
        else:
            click.echo(f"hover: Vs0 = {res['setpoint']['V_s0']:.4g} V; " + ", ".join(
                f"{k} = {v:.4g}" for k, v in res["gains"].items()))
            click.echo("poles [1/s]: " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in res["poles"]))
        return
    if frf_path and not report:
        raise click.UsageError("--frf draws the measured response in the report: give "
                               "--report FILE.pdf too")
    check_outputs([("-o", output), ("--report", report)], [rig] + ([frf_path] if frf_path else []),
                  {"-o": (".mat",), "--report": (".pdf",)})
    lin = api.linearize(rig, elev=elev, u1=u1, setup=setup, typical=typical,
                        typical_hint=TYPICAL_HINT)
    if lin.typical:
        click.echo(f"heli-id: note: {lin.typical}", err=True)
    res = lin.data
    notes = lin.report(report, frf=frf_path, command=command_line()) if report else []
    if output:
        lin.to_mat(output)
    if as_json:
        click.echo(json.dumps(json_safe(res), allow_nan=False))
        return
    sp = res["setpoint"]
    click.echo(f"setpoint: elev = {sp['elev']:.4g} rad, u1 = {sp['u1']:.4g} MU, "
               f"u2 = {sp['u2']:.4g} MU")
    click.echo("poles [1/s]: " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in res["poles"]))
    for k, v in res["transfer"].items():
        click.echo(f"  {k}: static gain {v['static_gain']:.4g}")
    for k, v in res["coupling"]["relative_peak"].items():
        d = "may be dropped" if res["coupling"]["droppable"][k] else "not negligible"
        click.echo(f"  coupling {k}: {v:.3g} of the direct channel ({d})")
    for n in notes:
        click.echo(f"  note: {n}")
    written = [p for p in (output, report) if p]
    if written:
        click.echo(f"wrote {', '.join(written)}")


@click.command()
@click.argument("rig", type=click.Path(dir_okay=False))
@setpoint_options
@model_options
@click.option("--report", type=click.Path(),
              help="PDF with the Bode and step plots of every channel.")
@click.option("--json", "as_json", is_flag=True, help="Print the rules as one JSON object.")
@handle_errors
def sampling(rig, elev, u1, setup, typical, report, as_json):
    """Sampling period from the Bode magnitude (3 % of peak = Nyquist) and from step responses
    (rise time over 4-10 samples), for every input-output pair (manual chapter 4)."""
    from heli_id import api
    from heli_id.io.atomic import check_outputs
    from heli_id.report.background import drawer
    from heli_id.workflows.runner import json_safe

    check_outputs([("--report", report)], [rig], {"--report": (".pdf",)})
    with drawer(report) as draw:                # matplotlib loads while the model is analysed
        an = api.sampling(rig, elev=elev, u1=u1, setup=setup, typical=typical,
                          typical_hint=TYPICAL_HINT)
        note_typical(an.rig)
        if report:
            from heli_id.models.rig import sampling_document

            draw.write_report(sampling_document(an.rig, an.analysis, command_line()), report)
    res = an.summary
    rules = res["sampling"]
    rec = res["recommended_sampling"]
    if as_json:
        click.echo(json.dumps(json_safe({"setpoint": res["setpoint"], "sampling": rules,
                                         "recommended": rec}), allow_nan=False))
        return
    for key, r in rules.items():
        parts = []
        if "bode_Ts_s" in r:
            parts.append(f"Bode: Ts <= {r['bode_Ts_s']:.3g} s")
        if "step_Ts_range_s" in r:
            lo, hi = r["step_Ts_range_s"]
            parts.append(f"step: Ts in [{lo:.3g}, {hi:.3g}] s (Tr = {r['rise_time_s']:.3g} s)")
        parts += [r[k] for k in ("note", "bode_note", "step_note") if k in r]
        click.echo(f"  {key}: " + "; ".join(parts))
    if rec:
        click.echo(f"recommended: Ts = {rec['Ts_s']:g} s (every channel's bound holds; the "
                   f"tightest is {rec['channel']}, {rec['rule']}: Ts <= {rec['bound_s']:.3g} s)")
    if report:
        click.echo(f"wrote {report}")
