"""``heli-id batch MANIFEST.toml...``: re-identify a lab's rigs."""

from __future__ import annotations

import sys
import time

import click

from heli_id.cli.common import handle_errors, refuse


class Progress:
    """One updating line on a terminal (rig, run, elapsed), plain lines otherwise."""

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, text: str) -> None:
        line = f"{time.perf_counter() - self.t0:7.1f} s  {text}"
        if self.tty:
            click.echo("\r\x1b[2K" + line, err=True, nl=False)
            if "FAILED" in text or text.endswith("done"):
                click.echo("", err=True)
        else:
            click.echo(line, err=True)

    def close(self):
        if self.tty:
            click.echo("", err=True)


@click.command()
@click.argument("manifests", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--jobs", default=1, show_default=True, type=click.IntRange(1, 256),
              help="Rigs identified in parallel processes.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Run on a dask distributed cluster (e.g. tls://host:8786). Without TLS the "
                   "scheduler and its workers must be on a trusted network: dask sends tasks "
                   "as pickles.")
@click.option("--tls-ca-file", type=click.Path(dir_okay=False, exists=True),
              help="CA certificate of the cluster (TLS; or dask's own configuration).")
@click.option("--tls-cert", type=click.Path(dir_okay=False, exists=True),
              help="This client's certificate (TLS).")
@click.option("--tls-key", type=click.Path(dir_okay=False, exists=True),
              help="This client's private key (TLS).")
@click.option("--out", default="batch", show_default=True, type=click.Path(file_okay=False),
              help="Output folder: RIG/params.toml, RIG/report.pdf, summary.csv, comparison.pdf.")
@click.option("--force", is_flag=True, help="Redo every run, even those whose inputs are unchanged.")
@click.option("--baseline", type=click.Path(file_okay=False),
              help="An earlier batch folder: mark parameters that drifted since.")
@click.option("--drift-sigma", default=3.0, show_default=True, type=float,
              help="Drift threshold in combined standard errors.")
@handle_errors
def batch(manifests, jobs, scheduler, tls_ca_file, tls_cert, tls_key, out, force, baseline,
          drift_sigma):
    """Identify every rig of the manifests: runs ordered by their parameter dependencies, each
    fed what was identified before it; failures isolated (exit 1 if any)."""
    from heli_id import api
    from heli_id.workflows.batch import plain_tcp_warning, sigma_text

    if not 0 < drift_sigma < float("inf"):    # in the option's own words (the API: keyword's)
        refuse(f"--drift-sigma {drift_sigma}: the drift threshold is a positive, finite number "
               "of combined standard errors")
    tls = {k: v for k, v in (("ca_file", tls_ca_file), ("cert", tls_cert), ("key", tls_key)) if v}
    if tls and not scheduler:
        raise click.UsageError("--tls-* options go with --scheduler")
    warning = plain_tcp_warning(scheduler)
    if warning:
        click.echo(f"heli-id: warning: {warning}", err=True)
    prog = Progress()
    results = api.batch(list(manifests), out=out, jobs=jobs, scheduler=scheduler, force=force,
                        baseline=baseline, drift_sigma=drift_sigma, progress=prog, tls=tls or None)
    prog.close()
    bad = 0
    for r in results:
        n_ok = sum(s.state in ("done", "reused") for s in r.statuses)
        reused = sum(s.state == "reused" for s in r.statuses)
        click.echo(f"{r.rig_id}: {n_ok}/{len(r.statuses)} runs ok ({reused} reused)"
                   + (f", {r.params_path}" if r.params_path else
                      ", no run succeeded: no params.toml written"))
        for s in r.statuses:
            if s.state in ("failed", "skipped"):
                bad += 1
                click.echo(f"  {s.state}: {s.name} ({s.experiment}): {s.message}")
        moved = [d for d in r.drift if d.get("drifted")]
        for d in moved:
            click.echo(f"  drift: {d['parameter']} {d['old']:.6g} -> {d['new']:.6g} {d['unit']} "
                       f"({sigma_text(d['sigma'])})")
    click.echo(f"wrote {out}/summary.csv" + (f" and {out}/comparison.pdf" if any(
        r.params_path for r in results) else ""))
    if bad:
        click.echo(f"heli-id: error: {bad} run(s) failed or were skipped", err=True)
        sys.exit(1)
