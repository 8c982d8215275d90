"""Batch re-identification of a lab's rigs (``heli-id batch``; ``interface.md``, "Batch
manifests").

A manifest holds one rig and its runs (experiment, data relative to the manifest, options).
Runs are ordered by what each experiment needs and gives (its declarations, not the file
order: a run that reads a parameter comes after the run that identifies it; ties keep the file
order), and each run is fed the parameters identified before it. Per rig: ``RIG/params.toml``
(merged, with provenance) and ``RIG/report.pdf`` (a summary page with the contents, then
every experiment's pages; a bookmark per run, every page numbered); across rigs
``summary.csv`` and ``comparison.pdf``, covering every rig folder in the output folder (rigs
of earlier batches included, and said).

A failing run stops only the runs that depend on it. A run whose inputs (the hashes of its data
and of the files its options name, its options, ``set`` and ``run``, the upstream values and
matrices it reads, and the package version) are unchanged is reused from ``RIG/runs/NAME/``, a
data-only cache (:mod:`heli_id.workflows.batch.cache`) holding its results and its own report pages, so an
unchanged rerun draws nothing (the rig report and comparison.pdf are redrawn only when what
they show changed); ``force`` redoes every run, and an
interrupted batch resumes where it stopped. ``baseline`` marks the parameters that moved beyond
``drift_sigma`` combined standard errors since an earlier batch. Rigs run in parallel processes
(``jobs``) or on a dask distributed cluster (``scheduler``, with TLS when given).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from heli_id import experiments
from heli_id.errors import HeliIdError, InputError
from heli_id.workflows.batch import cache
from heli_id.workflows.batch.checks import check_inputs, check_keys, option_files
from heli_id.io.atomic import inside, read_nofollow, refuse_empty, remove_stale
from heli_id.io.params import ParameterSet, load_toml
from heli_id.models.modelfile import is_path
from heli_id.report.document import value_text
from heli_id.workflows.batch.reports import (RigResult, RunStatus, check_baseline,  # noqa: F401
                                             compare_baseline, draw_if_changed, other_rigs,
                                             outliers, readable_pdf, remove_own, sigma_text,
                                             summary_blocks, write_comparison, write_own,
                                             write_summary)

KEY_VERSION = 2


@dataclass
class Run:
    name: str
    experiment: str
    data: list[str]
    options: dict[str, Any]
    sets: dict[str, Any] = field(default_factory=dict)
    index: int = 0
    runs: list[str] = field(default_factory=list)     # HDF5 runs to read (``run = …``)


@dataclass
class Manifest:
    path: str
    rig_id: str
    kind: str
    runs: list[Run]


_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
RESERVED = ("summary.csv", "comparison.pdf")          # the batch's own files in --out


def check_name(value: Any, what: str, where: str) -> str:
    """A rig id or a run name is a folder's name inside ``--out``, never a path: letters,
    digits, '-', '_' and '.' (not '..', not first), and none of the batch's own files."""
    if not isinstance(value, str) or not _NAME.fullmatch(value) or ".." in value:
        raise InputError(f"{where}: {what} {value!r} is not a name: use letters, digits, '-', "
                         "'_' and '.' (not '..', not first)")
    if value.lower() in RESERVED:
        raise InputError(f"{where}: {what} {value!r} is the name of a file the batch writes "
                         f"({', '.join(RESERVED)}): choose another")
    return value


def load_manifest(path: str) -> Manifest:
    doc = load_toml(path, "manifest")
    check_keys(doc, path)
    rig = doc.get("rig")
    if not isinstance(rig, dict) or not isinstance(rig.get("id"), str):
        raise InputError(f"{path}: the manifest needs [rig] with id = \"…\"")
    check_name(rig["id"], "[rig] id", path)
    runs_doc = doc.get("run")
    if not isinstance(runs_doc, list) or not runs_doc:
        raise InputError(f"{path}: the manifest has no [[run]] entries")
    base = os.path.dirname(os.path.abspath(path))
    runs, names = [], set()
    for i, r in enumerate(runs_doc):
        where = f"{path}: run {i + 1}"
        exp = r.get("experiment")
        if exp not in experiments.REGISTRY:
            from heli_id.errors import suggestion

            raise InputError(f"{where}: unknown experiment {exp!r}"
                             f"{suggestion(str(exp), experiments.REGISTRY)} (experiments: "
                             f"{', '.join(experiments.names())})")
        data = r.get("data")
        if isinstance(data, str):
            data = [data]
        if not isinstance(data, list) or not data or not all(isinstance(d, str) for d in data):
            raise InputError(f"{where}: 'data' must be a file or a list of files")
        opts = r.get("options", {})
        if not isinstance(opts, dict):
            raise InputError(f"{where}: 'options' must be a table")
        opts = dict(opts)
        for o in experiments.get(exp).all_options():
            v = opts.get(o.name)
            if isinstance(v, str) and (o.path or (o.file and is_path(v))):   # not a bundled name
                opts[o.name] = os.path.normpath(os.path.join(base, v))
            elif isinstance(v, list) and o.path and all(isinstance(x, str) for x in v):
                opts[o.name] = [os.path.normpath(os.path.join(base, x)) for x in v]
        if "name" in r and (not isinstance(r["name"], str) or not r["name"].strip()):
            raise InputError(f"{where}: name = {r['name']!r}: give the run a name, or leave "
                             "name out")
        if r.get("name") in names:
            raise InputError(f"{where}: run name {r['name']!r} is given twice in the manifest")
        name = r.get("name") or exp + "".join(
            f"-{os.path.splitext(os.path.basename(str(v)))[0]}" for k, v in sorted(opts.items())
            if k in ("axis", "motor", "model"))
        check_name(name, "run name" if r.get("name") else "the run's name (give name = …)",
                   where)
        if name in names:
            k = 2
            while f"{name}-{k}" in names:
                k += 1
            name = f"{name}-{k}"
        names.add(name)
        sel = r.get("run", [])
        sel = [sel] if isinstance(sel, str) else sel
        if not isinstance(sel, list) or not all(isinstance(x, str) for x in sel):
            raise InputError(f"{where}: 'run' must name an HDF5 run or a list of them")
        sets = r.get("set", {})
        if not isinstance(sets, dict):
            raise InputError(f"{where}: 'set' must be a table of metadata")
        runs.append(Run(name, exp, [os.path.normpath(os.path.join(base, d)) for d in data],
                        dict(opts), dict(sets), i, list(sel)))
    return Manifest(os.path.abspath(path), rig["id"], rig.get("kind", "ce150"), runs)


def check_model_files(man: Manifest, out: str) -> None:
    """A file a run executes (a model file: ``Option.file``) is never one inside the batch's
    own output folder (links resolved): whoever can write there could run code as the person
    running the batch. One line naming the run."""
    root = os.path.realpath(out)
    for r in man.runs:
        for name, v, executed in option_files(r):
            real = os.path.realpath(v)
            if executed and os.path.commonpath([root, real]) == root:
                raise InputError(f"{man.path}: run {r.name}: {name} = {v!r} is inside the "
                                 f"output folder {out} ({real}): a model file is never run "
                                 "from an output folder")


def order_runs(man: Manifest) -> tuple[list[Run], dict[str, set[str]]]:
    """Topological order by needs/uses → gives (:class:`graphlib.TopologicalSorter`), ties in
    file order. Returns the order and each run's direct dependencies."""
    from graphlib import CycleError, TopologicalSorter

    gives, wants = {}, {}
    for r in man.runs:
        e = experiments.get(r.experiment)
        try:
            opts = e.resolve_options(r.options)
        except HeliIdError:       # the run fails on its own when run; placed as by default
            opts = e.resolve_options({})
        gives[r.name] = {p.key for p in e.gives(opts)}
        wants[r.name] = set(e.needs(opts)) | set(e.uses(opts))
    deps: dict[str, set[str]] = {r.name: set() for r in man.runs}
    for r in man.runs:
        for key in wants[r.name]:
            providers = [q for q in man.runs if key in gives[q.name] and q.name != r.name]
            if providers:
                # the last provider in file order wins, as with --params files
                deps[r.name].add(providers[-1].name)
    ts = TopologicalSorter(deps)
    try:
        ts.prepare()
    except CycleError as e:
        raise InputError(f"{man.path}: rig {man.rig_id}: the runs depend on each other in a "
                         f"cycle ({', '.join(e.args[1])}): no run of the rig was run") from None
    by_name = {r.name: r for r in man.runs}
    order, ready = [], []
    while ts.is_active():
        ready.extend(by_name[n] for n in ts.get_ready())
        r = min(ready, key=lambda q: q.index)        # one at a time: ties in file order
        ready.remove(r)
        order.append(r)
        ts.done(r.name)
    return order, deps


def _sha(path: str) -> str:
    try:
        return hashlib.sha256(read_nofollow(path)).hexdigest()
    except OSError:
        return "missing"


def _named_file(spec: str) -> str:
    """The file an option names: a bundled model's own file for a bare name."""
    from heli_id.models.modelfile import BUNDLED, bundled_path

    return spec if is_path(spec) or spec not in BUNDLED else bundled_path(spec)


def run_key(run: Run, upstream: ParameterSet) -> str:
    """What a run's result depends on, hashed: unchanged key, reusable result."""
    from heli_id import __version__

    e = experiments.get(run.experiment)
    opts = e.resolve_options(run.options)
    keys = sorted(set(e.needs(opts)) | set(e.uses(opts)))
    ups = {k: [upstream.parameters[k].value, upstream.parameters[k].stderr]
           for k in keys if k in upstream.parameters}
    files = {name: [[os.path.basename(q), _sha(_named_file(q))] for q in p]
             if isinstance(p, list) else [os.path.basename(p), _sha(_named_file(p))]
             for name, p in
             {**e.path_options(opts), **e.file_options(opts)}.items()}
    blob = json.dumps({"v": KEY_VERSION, "heli_id": __version__, "experiment": run.experiment,
                       "options": run.options, "set": run.sets, "run": run.runs,
                       "inputs": [[os.path.basename(d), _sha(d)] for d in run.data],
                       "option_files": files, "upstream": ups,
                       "matrices": upstream.matrices}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def _execute(run: Run, merged: ParameterSet, man: Manifest, say):
    """Run one experiment: (outcome, None) or (None, failure message)."""
    from heli_id.workflows.runner import run_experiment

    say(f"[{man.rig_id}] {run.name}: running")
    try:
        outcome = run_experiment(run.experiment, run.data, upstream=merged, sets=run.sets,
                                 options=run.options, rig=man.rig_id, run=run.runs,
                                 command=f"heli-id batch {man.path} (run {run.name})")
    except HeliIdError as e:
        return None, str(e)
    except Exception as e:  # a bug in one run must not stop the lab's batch
        return None, f"internal error: {type(e).__name__}: {e}"
    # the cache keeps results (figures computed), not the raw data
    return replace(outcome, records=[], result=outcome.result.materialized()), None


def _one_run(run: Run, merged: ParameterSet, man: Manifest, runs_dir: str, force: bool,
             reports: bool, say):
    """(outcome or None, state, failure message): reused from the cache when its key is
    unchanged, else run, stored, and its report pages drawn. A bad option or a linked run
    folder fails this run alone."""
    try:
        folder = inside(runs_dir, run.name)
        remove_stale(folder)
        key = run_key(run, merged)
    except HeliIdError as e:
        return None, "failed", str(e)
    if not force:
        try:
            outcome = cache.load(folder, key)
            if reports and not readable_pdf(os.path.join(folder, "report.pdf")):
                _draw_run(outcome, folder)
            return outcome, "reused", ""
        except cache.CacheMiss as why:
            if str(why) != "no cache entry":
                say(f"[{man.rig_id}] {run.name}: warning: cache entry ignored ({why}); "
                    "the run is redone")
    outcome, error = _execute(run, merged, man, say)
    if outcome is None:
        return None, "failed", error
    cache.save(folder, key, outcome)
    if reports:
        _draw_run(outcome, folder)
    return outcome, "done", ""


def _stale(runs_dir: str, run: Run, error: str):
    """A failed run's last good result (its cache entry, whatever changed since), marked stale
    in its provenance, with the failure said; (None, error) where there is none. A failed
    rerun thus keeps what the rig file held instead of dropping it."""
    try:
        old = cache.load(os.path.join(runs_dir, run.name), None)
    except cache.CacheMiss:
        return None, error
    note = (f"stale: the last good result of run {run.name}, kept because its rerun failed "
            f"({error})")
    prov = {**old.provenance, "stale": note}
    return replace(old, provenance=prov, params=replace(old.params, provenance=[prov])), \
        f"{error}; its last good result is kept, stale"


def _draw_run(outcome, folder: str) -> None:
    """The run's own pages, titled with the rig and the run (several runs of one experiment
    stand apart in the rig's report)."""
    from heli_id.report import write_report

    title = (f"heli-id {outcome.result.experiment} — {outcome.params.rig_id or 'rig'}, run "
             f"{os.path.basename(folder)}")
    write_report(outcome.document(title=title), os.path.join(folder, "report.pdf"))


def run_rig(manifest_path: str, out: str, *, force: bool = False, baseline: str | None = None,
            drift_sigma: float = 3.0, progress: Callable[[str], None] | None = None,
            reports: bool = True) -> RigResult:
    """Identify one rig: every run of its manifest in dependency order."""
    say = progress or (lambda s: None)
    man = load_manifest(manifest_path)
    order, deps = order_runs(man)
    os.makedirs(out, exist_ok=True)
    rig_dir = inside(out, man.rig_id)
    runs_dir = inside(rig_dir, "runs")
    remove_stale(rig_dir)
    merged = ParameterSet(rig_id=man.rig_id, rig_kind=man.kind)
    done, statuses, failed = [], [], set()
    given_by: dict[str, str] = {}          # parameter -> the run whose value the rig now holds
    superseded: list[str] = []
    for run in order:
        bad = sorted(d for d in deps[run.name] if d in failed)
        if bad:
            statuses.append(RunStatus(run.name, run.experiment, "skipped",
                                      message=f"depends on failed run {', '.join(bad)}"))
            failed.add(run.name)
            say(f"[{man.rig_id}] {run.name}: skipped (depends on {', '.join(bad)})")
            continue
        t0 = time.perf_counter()
        outcome, state, error = _one_run(run, merged, man, runs_dir, force, reports, say)
        dt = time.perf_counter() - t0
        if outcome is None:
            failed.add(run.name)
            outcome, error = _stale(runs_dir, run, error)
            statuses.append(RunStatus(run.name, run.experiment, state, dt, error))
            say(f"[{man.rig_id}] {run.name}: FAILED: {error}")
            if outcome is None:
                continue
        else:
            statuses.append(RunStatus(run.name, run.experiment, state, dt, error))
        for k, p in outcome.result.parameters.items():
            if p.experiment.endswith("(fixed)"):
                continue                          # held at the value it was given: passed on
            old = merged.parameters.get(k) if k in given_by else None
            if old is None:
                given_by[k] = run.name
            elif (old.value, old.stderr) != (p.value, p.stderr):
                superseded.append(                # a later run identified it again: say so
                    f"{k:<12} {value_text(old, unit=False)} ({given_by[k]}) -> "
                    f"{value_text(p)} ({run.name})")
                given_by[k] = run.name
        merged = merged.update(ParameterSet(dict(outcome.result.parameters),
                                            dict(outcome.result.matrices), man.rig_id, man.kind,
                                            [outcome.provenance]))
        done.append(run.name)
        say(f"[{man.rig_id}] {run.name}: {state} in {dt:.1f} s")
    return _finish_rig(man, rig_dir, merged, done, statuses, baseline, drift_sigma, reports,
                       say, superseded)


REPORT_LAYOUT = 2    # the rig report's layout (2: contents, bookmarks, page numbers): a new
                     # layout redraws rig reports that their content alone would keep


def _finish_rig(man, rig_dir, merged, done, statuses, baseline, drift_sigma,
                reports, say=lambda s: None, superseded=()) -> RigResult:
    params_path = os.path.join(rig_dir, "params.toml")
    if done:
        write_own(params_path, merged.write)
    else:              # nothing to read back: none written, an old one of the batch's removed
        left = remove_own(params_path)
        params_path = None
        say(f"[{man.rig_id}] no run succeeded: no params.toml written"
            + (f" ({left})" if left else ""))
        if os.path.lexists(os.path.join(rig_dir, "report.pdf")):
            say(f"[{man.rig_id}] report.pdf is an earlier batch's: left as it was, not redrawn")
    drift = []
    if baseline:
        drift = compare_baseline(merged, os.path.join(baseline, man.rig_id, "params.toml"),
                                 drift_sigma)
    report_path = None
    if reports and done:
        report_path = os.path.join(rig_dir, "report.pdf")
        title = f"heli-id batch — {man.rig_id}"
        experiment = {s.name: s.experiment for s in statuses}
        runs = [(n, experiment[n], os.path.join(rig_dir, "runs", n, "report.pdf")) for n in done]
        blocks = summary_blocks(man, statuses, merged, drift, superseded)
        if not draw_if_changed(report_path, {"layout": REPORT_LAYOUT, "title": title,
                                             "summary": blocks,
                                             "runs": [_sha(p) for _, _, p in runs]},
                               lambda: assemble_report(report_path, title, blocks, runs),
                               say=lambda s: say(f"[{man.rig_id}] {s}")):
            say(f"[{man.rig_id}] report.pdf unchanged: not redrawn")
    params = {k: {"value": p.value, "stderr": p.stderr, "unit": p.unit,
                  "experiment": p.experiment} for k, p in merged.parameters.items()}
    return RigResult(man.rig_id, man.path, statuses, params_path, report_path, params, drift)


def assemble_report(path: str, title: str, summary, runs: list[tuple[str, str, str]]) -> None:
    """The rig's report: a fresh summary page with the contents (each run's first page), then
    each run's stored pages (not redrawn), a bookmark per run, every page numbered.
    ``runs``: (run name, experiment, its report.pdf)."""
    from heli_id.workflows.lab_report import assemble

    assemble(path, title, summary, runs, what="run", first_mark="Summary")


# ------------------------------------------------------------------ across rigs


def _rig_job(args):
    return _one_rig(*args, lambda s: print(s, file=sys.stderr, flush=True))


def _client(scheduler, tls: dict | None):
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask's distributed scheduler: "
                         "pip install 'heli-id[distributed]'") from None
    if not isinstance(scheduler, str):
        return scheduler, False
    security = None
    try:
        if tls:
            from distributed.security import Security

            security = Security(tls_ca_file=tls.get("ca_file"), tls_client_cert=tls.get("cert"),
                                tls_client_key=tls.get("key"), require_encryption=True)
        return Client(scheduler, security=security, timeout=CONNECT_TIMEOUT), True
    except Exception as e:       # dask's refusals: a bad address, no certificates, no answer
        text = " ".join(str(e).split()) or "no answer"
        raise InputError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: "
                         f"{text[:200]})") from None


CONNECT_TIMEOUT = "20s"
LOCAL_HOSTS = ("localhost", "127.0.0.1", "::1", "")


def plain_tcp_warning(scheduler: str) -> str | None:
    """The warning a plain ``tcp://`` address to another machine deserves: dask sends tasks
    and results as pickles, unencrypted and unauthenticated."""
    from urllib.parse import urlsplit

    if not isinstance(scheduler, str) or not scheduler.startswith("tcp://"):
        return None
    try:
        host = urlsplit(scheduler).hostname or ""
    except ValueError:
        return None
    if host in LOCAL_HOSTS:
        return None
    return (f"--scheduler {scheduler}: a plain tcp:// address to another machine: dask sends "
            "tasks as pickles, unencrypted; anyone on that network could run code here (use "
            "tls:// with --tls-* certificates)")


def _quiet_worker(parent: int | None = None) -> None:
    """A worker leaves Ctrl-C to the batch (which stops it); it would otherwise take the
    interrupt as one rig's failure and start the next queued rig. It dies with the batch: a
    batch killed outright (SIGKILL, no handler runs) leaves no worker writing on (a thread
    watches the parent; its atomic writes leave no half file)."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = parent or os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="heli-id-parent-watch", daemon=True).start()


PARENT_POLL_S = 0.2


def _in_processes(args: list, jobs: int) -> list[RigResult]:
    """The rigs in ``jobs`` processes. Ctrl-C stops at once: queued rigs are cancelled, the
    workers terminated (their atomic writes leave no half file: the runs that finished are
    kept in the cache, and the next batch resumes from them)."""
    from concurrent.futures import ProcessPoolExecutor

    ex = ProcessPoolExecutor(max_workers=jobs, initializer=_quiet_worker,
                             initargs=(os.getpid(),))
    futures: list = []
    try:
        futures = [ex.submit(_rig_job, a) for a in args]
        results = [f.result() for f in futures]
    except BaseException:
        for f in futures:
            f.cancel()
        for p in list((getattr(ex, "_processes", None) or {}).values()):
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown()
    return results


def _one_rig(m, out, force, baseline, sigma, say) -> RigResult:
    try:
        return run_rig(m, out, force=force, baseline=baseline, drift_sigma=sigma, progress=say)
    except HeliIdError as e:       # the rig as a whole (a cycle, a linked rig folder): said so
        try:
            rig_id = load_manifest(m).rig_id
        except HeliIdError:
            rig_id = os.path.basename(m)
        return RigResult(rig_id, m, [RunStatus(f"rig {rig_id}", "every run", "failed",
                                               message=str(e))], None, None, {})


def run_batch(manifests: list[str], out: str, *, jobs: int = 1, scheduler=None,
              force: bool = False, baseline: str | None = None, drift_sigma: float = 3.0,
              progress: Callable[[str], None] | None = None,
              tls: dict | None = None) -> list[RigResult]:
    """Every rig of the manifests; then summary.csv and comparison.pdf over every rig in
    ``out`` (those of earlier batches too: ``merged_rigs`` on the first result says which)."""
    say = progress or (lambda s: None)
    refuse_empty(out, "--out")
    if isinstance(scheduler, str) and not scheduler.strip():
        raise InputError("--scheduler '': give the dask scheduler's address (tls://HOST:PORT), "
                         "or leave --scheduler out to run here")
    ids, mans = {}, []
    for m in manifests:
        man = load_manifest(m)
        if man.rig_id in ids:
            raise InputError(f"{m}: rig '{man.rig_id}' is also in {ids[man.rig_id]}")
        ids[man.rig_id] = m
        check_model_files(man, out)
        mans.append(man)
    check_inputs(mans, out)                 # before anything is written
    if baseline:
        check_baseline(baseline, [m.rig_id for m in mans])
    os.makedirs(out, exist_ok=True)
    remove_stale(out)
    args = [(m, out, force, baseline, drift_sigma) for m in manifests]
    if scheduler:
        client, own = _client(scheduler, tls)
        try:
            results = client.gather(client.map(_rig_job, args, pure=False))
        finally:
            if own:
                client.close()
    elif jobs > 1 and len(args) > 1:
        results = _in_processes(args, jobs)
    else:
        results = [_one_rig(*a, say) for a in args]
    earlier = other_rigs(out, {r.rig_id for r in results})
    if earlier:
        say(f"summary.csv and comparison.pdf also hold the rigs of earlier batches in {out}: "
            + ", ".join(r.rig_id for r in earlier))
    everything = results + earlier
    write_summary(everything, out)
    if any(r.parameters for r in everything):
        write_comparison(everything, out, force, say)
    else:
        say(f"no rig in {out} has parameters: comparison.pdf not drawn")
    return results
