"""What a batch writes beside its runs: each run's and rig's state, the rig report's summary
blocks, the drift against a baseline, ``summary.csv`` and ``comparison.pdf`` across rigs, and
the rule that redraws a PDF only when what it shows changed (:func:`draw_if_changed`)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable

from heli_id.errors import HeliIdError, InputError
from heli_id.io.atomic import read_nofollow, write_text
from heli_id.io.params import ParameterSet, read_params


def readable_pdf(path: str) -> bool:
    """A regular file (not a link) that pypdf reads as a PDF with pages."""
    import logging

    from pypdf import PdfReader

    log = logging.getLogger("pypdf")
    level = log.level
    log.setLevel(logging.CRITICAL)            # its complaints about a damaged file: ours below
    try:
        return len(PdfReader(io.BytesIO(read_nofollow(path))).pages) > 0
    except Exception:                          # any damage: not readable, drawn again
        return False
    finally:
        log.setLevel(level)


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


def draw_if_changed(pdf: str, content: Any, draw: Callable[[], None],
                    force: bool = False, say: Callable[[str], None] = lambda s: None) -> bool:
    """Draw ``pdf`` unless it is a readable PDF drawn from this very content by this version
    of heli-id (``force``: draw anyway): the hash is kept beside it in ``.NAME.key`` (a line of
    text), written after a drawing succeeded. A key file that cannot be read, or a PDF that
    is damaged or a link, means "draw", said in one line. Returns whether it drew."""
    from heli_id import __version__

    key = hashlib.sha256(json.dumps([__version__, content], sort_keys=True,
                                    default=lambda o: sorted(o) if isinstance(o, (set, frozenset))
                                    else str(o)).encode()).hexdigest()
    side = key_file(pdf)
    name = os.path.basename(pdf)
    try:
        stored = read_nofollow(side, 4096).decode("ascii").strip()
    except FileNotFoundError:
        stored = None
    except (OSError, UnicodeDecodeError):
        stored = None
        if not force:
            say(f"warning: {side} is unreadable: {name} redrawn")
    if stored == key and not force:
        if readable_pdf(pdf):
            return False
        say(f"warning: {pdf} is not a readable PDF: redrawn")
    draw()
    write_text(side, key + "\n")
    return True


def key_file(path: str) -> str:
    """The key file the batch keeps beside a file it writes: ``.NAME.key``."""
    return os.path.join(os.path.dirname(path), f".{os.path.basename(path)}.key")


def write_own(path: str, write: Callable[[str], None]) -> None:
    """``write(path)``, then beside it ``.NAME.key``: the SHA-256 of the bytes written, by
    which a later batch knows the file as its own (:func:`remove_own`)."""
    write(path)
    write_text(key_file(path), hashlib.sha256(read_nofollow(path)).hexdigest() + "\n")


def remove_own(path: str) -> str | None:
    """Remove ``path`` and its key file if the batch wrote it (its bytes match the SHA-256 in
    the key file; a link is never followed): None. Otherwise, where there is a file, it is
    left as it was, and why is returned (a foreign or hand-edited file)."""
    if not os.path.lexists(path):
        return None
    try:
        stored = read_nofollow(key_file(path), 4096).decode("ascii").strip()
        own = hashlib.sha256(read_nofollow(path)).hexdigest() == stored
    except (OSError, UnicodeDecodeError):
        own = False
    if not own:
        return f"{path} is not the batch's own (no matching key): left as it was"
    for p in (path, key_file(path)):
        os.unlink(p)
    return None


def check_baseline(baseline: str, rig_ids=()) -> None:
    """A baseline is an earlier batch's output folder: one with rig folders holding
    params.toml (not a rig folder itself, not a missing path); the files of the rigs
    ``rig_ids`` there are read (a broken one refused before any run)."""
    if not os.path.isdir(baseline):
        raise InputError(f"{baseline}: no such baseline folder (give the --out folder of an "
                         "earlier batch)")
    if os.path.exists(os.path.join(baseline, "params.toml")):
        raise InputError(f"{baseline}: this is one rig's folder; --baseline takes the whole "
                         f"earlier batch folder ({os.path.dirname(os.path.abspath(baseline))})")
    if not any(os.path.exists(os.path.join(baseline, d, "params.toml"))
               for d in os.listdir(baseline)):
        raise InputError(f"{baseline}: holds no rig's params.toml: not the output folder of a "
                         "batch")
    for rig_id in rig_ids:
        path = os.path.join(baseline, rig_id, "params.toml")
        try:
            if os.path.exists(path):
                read_params(path)
        except HeliIdError as e:
            raise InputError(f"--baseline {baseline}: rig {rig_id}: {e} (no run was "
                             "run)") from None


def compare_baseline(now: ParameterSet, old_path: str, k: float) -> list[dict[str, Any]]:
    """Parameters that moved since the baseline, in combined standard errors. A value without
    a standard error (given, not fitted) has drifted only if it changed at all."""
    if not os.path.exists(old_path):
        return [{"parameter": "*", "note": f"no baseline at {old_path}"}]
    old = read_params(old_path)
    rows = []
    for name, p in now.parameters.items():
        q = old.parameters.get(name)
        if q is None:
            continue
        change = p.value - q.value
        comb = math.hypot(p.stderr or 0.0, q.stderr or 0.0)
        if comb > 0:
            z = abs(change) / comb
        else:
            z = 0.0 if change == 0 else float("inf")
        rows.append({"parameter": name, "old": q.value, "new": p.value, "unit": p.unit,
                     "change": change, "sigma": z, "drifted": bool(z > k)})
    return rows


def summary_blocks(man, statuses, merged, drift, superseded=()):
    """The rig report's first page: what was identified (not how this batch went, reused or
    redone: an unchanged rerun keeps the page, and the PDF is not redrawn)."""
    rows = [f"{'run':<28} {'experiment':<20} {'result':<10} note"]
    for s in statuses:
        state = "identified" if s.state in ("done", "reused") else s.state
        rows.append(f"{s.name:<28} {s.experiment:<20} {state:<10} {s.message}")
    w = max([12] + [len(k) for k in merged.parameters])
    def se(p):                     # an infinite error is said, as in the runs' own reports
        if p.stderr is None:
            return " " * 12
        return f"± {p.stderr:<10.3g}" if math.isfinite(p.stderr) else f"{'(not ident.)':<12}"
    pars = [f"{'parameter':<{w}} {'value':>14}   {'std. error':<10} {'unit':<16} experiment"] + [
        f"{k:<{w}} {p.value:>14.6g} {se(p)} {p.unit:<16} {p.experiment}"
        for k, p in merged.parameters.items()]
    blocks = [("Manifest", [man.path]), ("Runs (in dependency order)", rows),
              ("Parameters", pars)]
    if superseded:
        blocks.append(("Superseded (identified again by a later run, named last: the rig "
                       "holds its value)", list(superseded)))
    if drift:
        moved = [f"{d['parameter']:<12} {d['old']:.6g} -> {d['new']:.6g} {d['unit']} "
                 f"({sigma_text(d['sigma'])})" for d in drift if d.get("drifted")]
        blocks.append(("Drift since the baseline", moved or ["no parameter moved beyond its "
                                                             "combined uncertainty"]))
    return blocks


def sigma_text(z: float) -> str:
    return f"{z:.3g} sigma" if math.isfinite(z) else "changed, no standard error"


def other_rigs(out: str, ids: set[str]) -> list[RigResult]:
    """Rigs identified by earlier batches into the same output folder (their params.toml)."""
    found = []
    for d in sorted(os.listdir(out)):
        p = os.path.join(out, d, "params.toml")
        if d in ids or os.path.islink(os.path.join(out, d)) or os.path.islink(p) \
                or not os.path.isfile(p):
            continue                    # a link inside the output folder is never followed
        try:
            ps = read_params(p)
        except HeliIdError:
            continue
        found.append(RigResult(ps.rig_id or d, "", [], p, None,
                               {k: {"value": q.value, "stderr": q.stderr, "unit": q.unit,
                                    "experiment": q.experiment} for k, q in ps.parameters.items()}))
    return found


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
    standard errors (none among fewer than three rigs: of two, neither is the odd one)."""
    marked: set[str] = set()
    if len(values) < 3:
        return marked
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


def write_comparison(results: list[RigResult], out: str, force: bool = False,
                     say: Callable[[str], None] = lambda s: None) -> str:
    from heli_id.report.compare import comparison_pdf

    names = sorted({k for r in results for k in r.parameters})
    table = {}
    for k in names:
        vals = [(r.rig_id, r.parameters[k]["value"], r.parameters[k]["stderr"] or 0.0)
                for r in results if k in r.parameters]
        unit = next(r.parameters[k]["unit"] for r in results if k in r.parameters)
        table[k] = (unit, vals, outliers(vals))
    path = os.path.join(out, "comparison.pdf")
    draw_if_changed(path, table, lambda: comparison_pdf(table, path), force, say)
    return path
