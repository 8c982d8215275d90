"""One document from several parts, for a lab report: a contents page, then each part's
pages, a bookmark per part, every page numbered (:func:`assemble`); ``heli-id report
PARAMS.toml… -o LAB.pdf`` composes parameter files so (:func:`lab_report`), one part per
experiment that contributed to each file (its page 1, rebuilt from the file's provenance,
and its appendix; the figures need the records, and stay in each fit's own report), and the
batch's rig report assembles its runs' stored reports with the same :func:`assemble`."""

from __future__ import annotations

import io
import os
import tempfile
from typing import Sequence

from heli_id.errors import InputError
from heli_id.io.atomic import atomic_path, check_outputs, read_nofollow
from heli_id.io.params import read_params


def assemble(path: str, title: str, summary, parts: Sequence[tuple[str, str, str]], *,
             what: str = "part", first_mark: str = "Contents") -> None:
    """Write ``path``: a fresh summary page (``summary``: its text blocks) with the contents
    (each part's first page), then each part's pages (not redrawn), a bookmark per part,
    every page numbered. ``parts``: (name, kind, its PDF); ``what`` heads the contents'
    first column, ``first_mark`` is the summary page's bookmark."""
    from pypdf import PdfReader, PdfWriter

    from heli_id.report import Document, write_report
    from heli_id.report.pdf import page_number_overlay

    readers = [PdfReader(io.BytesIO(read_nofollow(p))) for _, _, p in parts]   # opened once
    counts = [len(r.pages) for r in readers]
    w = max([28] + [len(n) + 1 for n, _, _ in parts])
    with atomic_path(path) as tmp:
        first = 1                      # pages of the summary itself: known once it is drawn
        while True:
            start = first + 1
            contents = [f"{what:<{w}} {'experiment':<20} page"]
            for (name, kind, _), n in zip(parts, counts):
                contents.append(f"{name:<{w}} {kind:<20} {start}")
                start += n
            write_report(Document(title, list(summary) + [("Contents", contents)]), tmp,
                         title=title)
            drawn = len(PdfReader(tmp).pages)
            if drawn == first:
                break
            first = drawn
        writer = PdfWriter()
        writer.append(tmp, outline_item=first_mark)
        for (name, kind, _), reader in zip(parts, readers):
            writer.append(reader, outline_item=f"{name} ({kind})")
        sizes = [(float(pg.mediabox.width) / 72, float(pg.mediabox.height) / 72)
                 for pg in writer.pages]
        try:
            page_number_overlay(sizes, tmp + ".numbers")
            for page, number in zip(writer.pages, PdfReader(tmp + ".numbers").pages):
                page.merge_page(number)
            writer.add_metadata({"/Title": title, "/Creator": "heli-id"})
            with open(tmp + ".part", "wb") as fh:
                writer.write(fh)
            os.replace(tmp + ".part", tmp)
        finally:
            for extra in (tmp + ".numbers", tmp + ".part"):
                if os.path.exists(extra):
                    os.remove(extra)


def file_documents(path: str) -> list[tuple[str, object]]:
    """(experiment, Document) for each experiment a parameter file records, in order: its
    parameters, the file's matrices (when one experiment made the file), the provenance's
    diagnostics, options, warnings and notes."""
    from heli_id.report.adapters import Facts
    from heli_id.report.document import facts_document

    ps = read_params(path)
    provs = [p for p in ps.provenance if isinstance(p, dict) and p.get("experiment")]
    if not provs:
        raise InputError(f"{path}: records no experiment ([[provenance]]): not a parameter "
                         "file a fit wrote")
    from heli_id.kinds import fitted_kinds, kind_of, load

    models = fitted_kinds()         # a model fit's parameters are all its own
    if kind_of(ps) in set(models) - {"greybox"}:    # read as its kind reads it (matrices
        load(path)                                  # against parameters; no model file)
    out = []
    for prov in provs:
        exp = str(prov["experiment"])
        keys = given_keys(exp, prov.get("options") or {})
        own = {k: p for k, p in ps.parameters.items()
               if (p.experiment == exp or p.experiment == f"{exp} (fixed)")
               and (keys is None or k in keys or exp in models)}
        facts = Facts(experiment=exp, parameters=own,
                      matrices=ps.matrices if len(provs) == 1 else {},
                      diagnostics=prov.get("diagnostics") or {},
                      options=prov.get("options") or {}, warnings=prov.get("warnings") or [],
                      notes=prov.get("notes") or [], inputs=prov.get("inputs") or [])
        rig = f"rig {ps.rig_id}" if ps.rig_id and ps.rig_id != "unknown" else \
            os.path.basename(path)
        out.append((exp, facts_document(facts, f"heli-id {exp} — {rig}",
                                        command=str(prov.get("command") or ""))))
    return out


def given_keys(experiment: str, options) -> set[str] | None:
    """The parameters one run of ``experiment`` with ``options`` gives (a rig file holds the
    elevation's and the azimuth's body-dynamics side by side); None when not known."""
    from heli_id import experiments

    try:
        exp = experiments.get(experiment)
        return {p.key for p in exp.gives(exp.resolve_options(options))}
    except Exception:        # noqa: BLE001 - an unknown or older experiment: match by name
        return None


def lab_report(files: Sequence[str], output: str, title: str | None = None) -> int:
    """``heli-id report PARAMS.toml… -o LAB.pdf``: one document with a contents page, one
    part per experiment of each file; the number of parts."""
    from heli_id.report import write_report

    check_outputs([("-o", output)], list(files), {"-o": (".pdf",)})
    parts = [(os.path.basename(f), exp, doc) for f in files for exp, doc in file_documents(f)]
    title = title or "heli-id lab report"
    summary = [("Parameter files", [os.path.abspath(f) for f in files])]
    with tempfile.TemporaryDirectory(prefix="heli-id-report-") as d:
        drawn = []
        for k, (name, exp, doc) in enumerate(parts):
            p = os.path.join(d, f"part{k}.pdf")
            write_report(doc, p)
            drawn.append((name, exp, p))
        assemble(output, title, summary, drawn)
    return len(parts)
