"""Batch re-identification of a lab's rigs (``heli-id batch``; ``interface.md``, "Batch
manifests").

A manifest holds one rig and its runs (experiment, data relative to the manifest, options).
Runs are ordered by what each experiment needs and gives (its declarations, not the file
order: a run that reads a parameter comes after the run that identifies it; ties keep the file
order), and each run is fed the parameters identified before it. Per rig: ``RIG/params.toml``
(merged, with provenance) and ``RIG/report.pdf`` (a summary page, then every experiment's
pages); across rigs ``summary.csv`` and ``comparison.pdf``.

A failing run stops only the runs that depend on it. A run whose inputs (file hashes, options,
the upstream values it reads) are unchanged is reused from ``RIG/runs/`` (``force`` redoes it),
so an interrupted batch resumes where it stopped. ``baseline`` marks the parameters that moved
beyond ``drift_sigma`` combined standard errors since an earlier batch. Rigs run in parallel
processes (``jobs``) or on a dask distributed cluster (``scheduler``).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import pickle
import sys
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from heli_id import experiments
from heli_id.errors import HeliIdError, InputError
from heli_id.io.atomic import write_bytes, write_text
from heli_id.io.params import ParameterSet, load_toml, read_params

CACHE_VERSION = 1


@dataclass
class Run:
    name: str
    experiment: str
    data: list[str]
    options: dict[str, Any]
    sets: dict[str, Any] = field(default_factory=dict)
    index: int = 0


@dataclass
class Manifest:
    path: str
    rig_id: str
    kind: str
    runs: list[Run]


def load_manifest(path: str) -> Manifest:
    doc = load_toml(path, "manifest")
    rig = doc.get("rig")
    if not isinstance(rig, dict) or not isinstance(rig.get("id"), str):
        raise InputError(f"{path}: the manifest needs [rig] with id = \"…\"")
    runs_doc = doc.get("run")
    if not isinstance(runs_doc, list) or not runs_doc:
        raise InputError(f"{path}: the manifest has no [[run]] entries")
    base = os.path.dirname(os.path.abspath(path))
    runs, names = [], set()
    for i, r in enumerate(runs_doc):
        where = f"{path}: run {i + 1}"
        exp = r.get("experiment")
        if exp not in experiments.REGISTRY:
            raise InputError(f"{where}: unknown experiment {exp!r} (experiments: "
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
            if o.path and isinstance(opts.get(o.name), str):
                opts[o.name] = os.path.normpath(os.path.join(base, opts[o.name]))
        name = r.get("name") or exp + "".join(f"-{v}" for k, v in sorted(opts.items())
                                               if k in ("axis", "motor", "model"))
        if name in names:
            k = 2
            while f"{name}-{k}" in names:
                k += 1
            name = f"{name}-{k}"
        names.add(name)
        runs.append(Run(name, exp, [os.path.normpath(os.path.join(base, d)) for d in data],
                        dict(opts), dict(r.get("set", {})), i))
    return Manifest(os.path.abspath(path), rig["id"], rig.get("kind", "ce150"), runs)


def order_runs(man: Manifest) -> tuple[list[Run], dict[str, set[str]]]:
    """Topological order by needs/uses → gives (:class:`graphlib.TopologicalSorter`), ties in
    file order. Returns the order and each run's direct dependencies."""
    from graphlib import CycleError, TopologicalSorter

    gives, wants = {}, {}
    for r in man.runs:
        e = experiments.get(r.experiment)
        opts = e.resolve_options(r.options)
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
        raise InputError(f"{man.path}: the runs depend on each other in a cycle "
                         f"({', '.join(e.args[1])})") from None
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
        with open(path, "rb") as fh:
            return hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        return "missing"


def run_key(run: Run, upstream: ParameterSet) -> str:
    e = experiments.get(run.experiment)
    opts = e.resolve_options(run.options)
    keys = sorted(set(e.needs(opts)) | set(e.uses(opts)))
    ups = {k: [upstream.parameters[k].value, upstream.parameters[k].stderr]
           for k in keys if k in upstream.parameters}
    blob = json.dumps({"v": CACHE_VERSION, "experiment": run.experiment, "options": run.options,
                       "set": run.sets, "inputs": [[os.path.basename(d), _sha(d)] for d in run.data],
                       "upstream": ups}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


@dataclass
class RunStatus:
    name: str
    experiment: str
    state: str              # done | reused | failed | skipped
    seconds: float = 0.0
    message: str = ""


@dataclass
class RigResult:
    rig_id: str
    manifest: str
    statuses: list[RunStatus]
    params_path: str | None
    report_path: str | None
    parameters: dict[str, dict[str, Any]]
    drift: list[dict[str, Any]] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return any(s.state in ("failed", "skipped") for s in self.statuses)


def _cached(cache: str, key: str):
    """The stored outcome of an unchanged run, or None."""
    if not os.path.exists(cache):
        return None
    try:
        with open(cache, "rb") as fh:
            stored = pickle.load(fh)
        return stored["outcome"] if stored.get("key") == key else None
    except Exception:       # a damaged cache entry is redone, not trusted
        return None


def _execute(run: Run, merged: ParameterSet, man: Manifest, say):
    """Run one experiment: (outcome, None) or (None, failure message)."""
    from heli_id.runner import run_experiment

    say(f"[{man.rig_id}] {run.name}: running")
    try:
        outcome = run_experiment(run.experiment, run.data, upstream=merged, sets=run.sets,
                                 options=run.options, rig=man.rig_id,
                                 command=f"heli-id batch {man.path} (run {run.name})")
    except HeliIdError as e:
        return None, str(e)
    except Exception as e:  # a bug in one run must not stop the lab's batch
        return None, f"internal error: {type(e).__name__}: {e}"
    # the cache keeps results (figures computed), not the raw data
    return replace(outcome, records=[], result=outcome.result.materialized()), None


def run_rig(manifest_path: str, out: str, *, force: bool = False, baseline: str | None = None,
            drift_sigma: float = 3.0, progress: Callable[[str], None] | None = None,
            reports: bool = True) -> RigResult:
    """Identify one rig: every run of its manifest in dependency order."""
    say = progress or (lambda s: None)
    man = load_manifest(manifest_path)
    order, deps = order_runs(man)
    rig_dir = os.path.join(out, man.rig_id)
    runs_dir = os.path.join(rig_dir, "runs")
    os.makedirs(runs_dir, exist_ok=True)
    merged = ParameterSet(rig_id=man.rig_id, rig_kind=man.kind)
    outcomes, statuses, failed = [], [], set()
    for run in order:
        bad = sorted(d for d in deps[run.name] if d in failed)
        if bad:
            statuses.append(RunStatus(run.name, run.experiment, "skipped",
                                      message=f"depends on failed run {', '.join(bad)}"))
            failed.add(run.name)
            say(f"[{man.rig_id}] {run.name}: skipped (depends on {', '.join(bad)})")
            continue
        key = run_key(run, merged)
        cache = os.path.join(runs_dir, f"{run.name}.pkl")
        t0 = time.perf_counter()
        outcome = None if force else _cached(cache, key)
        state = "reused"
        if outcome is None:
            outcome, error = _execute(run, merged, man, say)
            if outcome is None:
                statuses.append(RunStatus(run.name, run.experiment, "failed",
                                          time.perf_counter() - t0, error))
                failed.add(run.name)
                say(f"[{man.rig_id}] {run.name}: FAILED: {error}")
                continue
            write_bytes(cache, pickle.dumps({"key": key, "outcome": outcome}))
            state = "done"
        merged = merged.update(ParameterSet(dict(outcome.result.parameters),
                                            dict(outcome.result.matrices), man.rig_id, man.kind,
                                            [outcome.provenance]))
        outcomes.append(outcome)
        dt = time.perf_counter() - t0
        statuses.append(RunStatus(run.name, run.experiment, state, dt))
        say(f"[{man.rig_id}] {run.name}: {state} in {dt:.1f} s")
    return _finish_rig(man, rig_dir, merged, outcomes, statuses, baseline, drift_sigma, reports)


def _finish_rig(man, rig_dir, merged, outcomes, statuses, baseline, drift_sigma,
                reports) -> RigResult:
    params_path = os.path.join(rig_dir, "params.toml")
    merged.write(params_path)
    drift = []
    if baseline:
        drift = compare_baseline(merged, os.path.join(baseline, man.rig_id, "params.toml"),
                                 drift_sigma)
    report_path = None
    if reports and outcomes:
        from heli_id.report import Document, write_report

        report_path = os.path.join(rig_dir, "report.pdf")
        title = f"heli-id batch — {man.rig_id}"
        write_report([Document(title, summary_blocks(man, statuses, merged, drift))]
                     + [o.document() for o in outcomes], report_path, title=title)
    params = {k: {"value": p.value, "stderr": p.stderr, "unit": p.unit,
                  "experiment": p.experiment} for k, p in merged.parameters.items()}
    return RigResult(man.rig_id, man.path, statuses, params_path, report_path, params, drift)


def compare_baseline(now: ParameterSet, old_path: str, k: float) -> list[dict[str, Any]]:
    if not os.path.exists(old_path):
        return [{"parameter": "*", "note": f"no baseline at {old_path}"}]
    old = read_params(old_path)
    rows = []
    for name, p in now.parameters.items():
        q = old.parameters.get(name)
        if q is None or p.stderr is None or q.stderr is None:
            continue
        comb = math.hypot(p.stderr, q.stderr)
        z = abs(p.value - q.value) / comb if comb > 0 else float("inf")
        rows.append({"parameter": name, "old": q.value, "new": p.value, "unit": p.unit,
                     "change": p.value - q.value, "sigma": z, "drifted": bool(z > k)})
    return rows


def summary_blocks(man, statuses, merged, drift):
    rows = [f"{'run':<28} {'experiment':<20} {'state':<8} {'time':>7}  note"]
    for s in statuses:
        rows.append(f"{s.name:<28} {s.experiment:<20} {s.state:<8} {s.seconds:>6.1f}s  {s.message}")
    pars = [f"{k:<12} {p.value:>14.6g} ± {p.stderr or 0:<10.3g} {p.unit:<16} {p.experiment}"
            for k, p in merged.parameters.items()]
    blocks = [("Manifest", [man.path]), ("Runs (in dependency order)", rows),
              ("Parameters", pars)]
    if drift:
        moved = [f"{d['parameter']:<12} {d['old']:.6g} -> {d['new']:.6g} {d['unit']} "
                 f"({d['sigma']:.1f} sigma)" for d in drift if d.get("drifted")]
        blocks.append(("Drift since the baseline", moved or ["no parameter moved beyond its "
                                                             "combined uncertainty"]))
    return blocks


# ------------------------------------------------------------------ across rigs
def write_summary(results: list[RigResult], out: str) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["rig", "parameter", "value", "stderr", "unit", "experiment", "drift_sigma",
                "drifted"])
    for r in results:
        drift = {d["parameter"]: d for d in r.drift if "sigma" in d}
        for k, p in r.parameters.items():
            d = drift.get(k)
            w.writerow([r.rig_id, k, repr(p["value"]), "" if p["stderr"] is None else repr(p["stderr"]),
                        p["unit"], p["experiment"], "" if d is None else f"{d['sigma']:.3g}",
                        "" if d is None else str(d["drifted"]).lower()])
    path = os.path.join(out, "summary.csv")
    write_text(path, buf.getvalue())
    return path


def outliers(values: list[tuple[str, float, float]], k: float = 3.0) -> set[str]:
    """Rigs whose value differs from the weighted mean of the others by more than k combined
    standard errors."""
    marked = set()
    for i, (rig, v, s) in enumerate(values):
        others = [(v2, s2) for j, (_, v2, s2) in enumerate(values) if j != i and s2 and s2 > 0]
        if not others or not s:
            continue
        w = [1 / s2 ** 2 for _, s2 in others]
        m = sum(wi * v2 for wi, (v2, _) in zip(w, others)) / sum(w)
        sm = math.sqrt(1 / sum(w))
        spread = math.sqrt(sum((v2 - m) ** 2 for v2, _ in others) / len(others)) if len(others) > 1 else 0
        if abs(v - m) > k * math.sqrt(s ** 2 + sm ** 2 + spread ** 2):
            marked.add(rig)
    return marked


def write_comparison(results: list[RigResult], out: str) -> str:
    from heli_id.report.compare import comparison_pdf

    names = sorted({k for r in results for k in r.parameters})
    table = {}
    for k in names:
        vals = [(r.rig_id, r.parameters[k]["value"], r.parameters[k]["stderr"] or 0.0)
                for r in results if k in r.parameters]
        unit = next(r.parameters[k]["unit"] for r in results if k in r.parameters)
        table[k] = (unit, vals, outliers(vals))
    path = os.path.join(out, "comparison.pdf")
    comparison_pdf(table, path)
    return path


def _rig_job(args):
    manifest, out, force, baseline, sigma = args
    try:
        return run_rig(manifest, out, force=force, baseline=baseline, drift_sigma=sigma,
                       progress=lambda s: print(s, file=sys.stderr, flush=True))
    except HeliIdError as e:
        return RigResult(os.path.basename(manifest), manifest,
                         [RunStatus("manifest", "-", "failed", message=str(e))], None, None, {})


def run_batch(manifests: list[str], out: str, *, jobs: int = 1, scheduler: str | None = None,
              force: bool = False, baseline: str | None = None, drift_sigma: float = 3.0,
              progress: Callable[[str], None] | None = None) -> list[RigResult]:
    say = progress or (lambda s: None)
    os.makedirs(out, exist_ok=True)
    ids = {}
    for m in manifests:
        man = load_manifest(m)
        if man.rig_id in ids:
            raise InputError(f"{m}: rig '{man.rig_id}' is also in {ids[man.rig_id]}")
        ids[man.rig_id] = m
    args = [(m, out, force, baseline, drift_sigma) for m in manifests]
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--scheduler needs dask's distributed scheduler: "
                             "pip install 'heli-id[distributed]'") from None
        client = scheduler if not isinstance(scheduler, str) else Client(scheduler)
        try:
            futures = client.map(_rig_job, args, pure=False)
            results = client.gather(futures)
        finally:
            if isinstance(scheduler, str):
                client.close()
    elif jobs > 1 and len(args) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs) as ex:
            results = list(ex.map(_rig_job, args))
    else:
        results = []
        for m, *_ in args:
            try:
                results.append(run_rig(m, out, force=force, baseline=baseline,
                                       drift_sigma=drift_sigma, progress=say))
            except HeliIdError as e:
                results.append(RigResult(os.path.basename(m), m, [RunStatus(
                    "manifest", "-", "failed", message=str(e))], None, None, {}))
    write_summary(results, out)
    if any(r.parameters for r in results):
        write_comparison(results, out)
    return results
