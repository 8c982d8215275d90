"""The PDF report and the stand-alone figures for lab reports.

A report is one or more :class:`heli_id.report.document.Document`: for an experiment
(``quality.md``) a first page with the parameter table (values, standard errors, units), the
diagnostics, warnings and notes, the inputs with their SHA-256, and the command that
reproduces it; then the data with the fitted model, residuals and the experiment's other
figures, and its tables. Figures arrive as plain data (:class:`heli_id.report.figures.Figure`).
"""

from __future__ import annotations

import os
import textwrap
from typing import Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.io.atomic import atomic_path
from heli_id.report.document import Document, titled
from heli_id.report.text import table_groups
from heli_id.report.style import A4, COLUMN, matplotlib

FORMATS = ("pdf", "png", "svg", "pgf")
DENSE = 1000          # scatter points beyond which a series is drawn as an image


def envelope(x: np.ndarray, y: np.ndarray, n: int = 2000):
    """Min-max downsampling of a long line to about 2n points: the drawn envelope is the same,
    the vector file stays small."""
    if x.size <= 2 * n:
        return x, y
    k = int(np.ceil(x.size / n))
    m = (x.size // k) * k
    yb = y[:m].reshape(-1, k)
    xb = x[:m].reshape(-1, k)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    rows = np.arange(yb.shape[0])
    xs = np.column_stack([xb[rows, first], xb[rows, second]]).ravel()
    ys = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return np.r_[xs, x[m:]], np.r_[ys, y[m:]]


def draw(ax, fig_spec) -> None:
    """Draw one Figure spec on a matplotlib Axes."""
    for s in fig_spec.series:
        x, y = np.asarray(s.x, float), np.asarray(s.y, float)
        if s.style in ("line", "dashed", "step") and fig_spec.kind == "xy":
            x, y = envelope(x, y)
        label = s.label or None
        if fig_spec.kind == "stem":
            ax.vlines(x, 0, y, lw=1.2, label=label, colors=s.color)
            ax.plot(x, y, "o", ms=2.5, color=s.color)
        elif s.style == "points":      # a dense scatter as an image: small, fast to open
            ax.plot(x, y, "o", ms=3, mfc="none", label=label, rasterized=x.size > DENSE,
                    color=s.color)
        elif s.style in ("poles", "zeros"):        # × poles, ○ zeros (a pole-zero map)
            ax.plot(x, y, "x" if s.style == "poles" else "o", ms=6, mew=1.3, mfc="none",
                    label=label, color=s.color)
        elif s.style == "errorbar":
            ax.errorbar(x, y, yerr=None if s.yerr is None else np.asarray(s.yerr, float),
                        fmt="o", ms=3, capsize=2, label=label, color=s.color)
        elif s.style == "step":
            ax.step(x, y, where="post", label=label, color=s.color)
        elif s.style == "dashed":
            ax.plot(x, y, "--", label=label, color=s.color)
        else:
            ax.plot(x, y, "-", label=label, color=s.color)
    if fig_spec.band is not None:
        ax.axhline(fig_spec.band, color="k", ls=":", lw=0.8)
        ax.axhline(-fig_spec.band, color="k", ls=":", lw=0.8, label="99 % band")
    ax.set_xscale(fig_spec.xscale)
    ax.set_yscale(fig_spec.yscale)
    if fig_spec.ylim is not None:
        ax.set_ylim(*fig_spec.ylim)
    for axis, scale in ((ax.xaxis, fig_spec.xscale), (ax.yaxis, fig_spec.yscale)):
        if scale == "linear":          # plain tick labels: an offset "+8" is easily missed
            axis.get_major_formatter().set_useOffset(False)
            if axis is ax.xaxis:
                axis.get_major_locator().set_params(nbins=8)   # enough to read; ticks cost
    for x, label in fig_spec.vlines:
        ax.axvline(x, color="0.4", ls="--", lw=0.8)
        if label:
            ax.annotate(label, (x, 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                        rotation=90, va="top", ha="right", color="0.3")
    if fig_spec.x2 is not None:
        label, f = fig_spec.x2
        top = ax.secondary_xaxis("top", functions=(lambda x: x * f, lambda x: x / f))
        top.set_xlabel(label, fontsize=7)
        top.tick_params(labelsize=6)
    ax.set_xlabel(fig_spec.xlabel)
    ax.set_ylabel(fig_spec.ylabel)
    if any(s.label for s in fig_spec.series) or fig_spec.band is not None:
        ax.legend(loc="best", frameon=False)


def text_pages(pdf, plt, title: str, blocks: Sequence[tuple[str, list[str]]]) -> None:
    """Pages of monospace text; continues onto new pages as needed."""
    lines: list[tuple[str, str]] = [("title", t) for t in textwrap.wrap(title, 70)] + [("", "")]
    for head, body in blocks:
        if not body:
            continue
        lines.append(("head", head))
        for b in body:
            for w in textwrap.wrap(b, 100, subsequent_indent="    ") or [""]:
                lines.append(("", w))
        lines.append(("", ""))
    per_page, step = 70, 0.0131
    for k in range(0, len(lines), per_page):
        fig = plt.figure(figsize=A4)
        y, run, run_y = 0.96, [], 0.0

        def flush():          # consecutive body lines as one text: laid out once, not 70 times
            if run:
                fig.text(0.07, run_y, "\n".join(run), fontsize=7, family="monospace",
                         va="top", linespacing=step * A4[1] * 72 / 7)   # pitch = step
                run.clear()
        for kind, text in lines[k:k + per_page]:
            if kind == "title":
                flush()
                fig.text(0.07, y, text, fontsize=13, weight="bold")
                y -= 0.008
            elif kind == "head":
                flush()
                fig.text(0.07, y, text, fontsize=9.5, weight="bold")
            else:
                if not run:
                    run_y = y + 0.0085           # the top of a 7 pt line set at baseline y
                run.append(text)
            y -= step
        flush()
        pdf.savefig(fig)
        plt.close(fig)


def _figure_pages(pdf, plt, figures, header: str = "", per_page: int = 3) -> None:
    for k in range(0, len(figures), per_page):
        chunk = figures[k:k + per_page]
        h = A4[1] * len(chunk) / 3.3
        fig, axes = plt.subplots(len(chunk), 1, figsize=(A4[0], h))
        axes = np.atleast_1d(axes)
        for ax, spec in zip(axes, chunk):
            draw(ax, spec)
            if spec.caption:
                # y given: matplotlib does not measure the tick labels to place the title
                ax.set_title("\n".join(textwrap.wrap(spec.caption, 125)), loc="right",
                             fontsize=8, style="italic", y=1.0, pad=30 if spec.x2 else 6)
        # fixed margins (in inches, whatever the page height): tight_layout would draw the
        # page twice to measure it
        # a second x axis on top (lags in samples) lifts the caption above it: room for both
        top = 0.6 + (0.45 if chunk[0].x2 else 0.0)
        gap = 0.55 + (0.3 if any(c.x2 for c in chunk[1:]) else 0.0)
        fig.subplots_adjust(left=0.9 / A4[0], right=1 - 0.3 / A4[0], top=1 - top / h,
                            bottom=0.5 / h, hspace=gap * 3.3 / max(len(chunk), 1))
        if header:                        # which report a loose page belongs to
            fig.text(0.9 / A4[0], 1 - 0.25 / h, header, fontsize=7, color="0.35")
        pdf.savefig(fig)
        plt.close(fig)


def table_blocks(tables, width: int = 100) -> list[tuple[str, list[str]]]:
    """Tables as text blocks; a table wider than the page's ``width`` characters is split into
    column groups, each repeating the first (name) column, rather than wrapped mid-row."""
    out = []
    for t in tables:
        for k, lines in enumerate(table_groups(t, width)):
            out.append((t.title if k == 0 else f"{t.title} (continued)", lines))
    return out


def render(pdf, plt, doc: Document) -> None:
    """The pages of one document: its text sections and tables, then its figures (each
    figure page headed with the document's title; absolute paths cut to file names)."""
    doc = titled(doc)
    text_pages(pdf, plt, doc.title, list(doc.sections) + table_blocks(doc.tables))
    if doc.figures:
        _figure_pages(pdf, plt, doc.figures, doc.title, doc.per_page)
    if doc.appendix:
        text_pages(pdf, plt, f"{doc.title}: appendix", doc.appendix)


def write_report(documents: Document | Sequence[Document], path: str | os.PathLike, *,
                 title: str | None = None) -> None:
    """Write the PDF of one document (or several, for a rig) atomically."""
    _, plt = matplotlib(report=True)
    from matplotlib.backends.backend_pdf import PdfPages

    docs = [documents] if isinstance(documents, Document) else list(documents)
    with atomic_path(path) as tmp:
        with PdfPages(tmp, metadata={"Creator": "heli-id",
                                     "Title": title or docs[0].title}) as pdf:
            for d in docs:
                render(pdf, plt, d)


def page_number_overlay(sizes: Sequence[tuple[float, float]], path: str | os.PathLike) -> None:
    """A PDF of transparent pages, one per ``(width, height)`` [in], each with only "page k of
    N" at the top right, level with a figure page's header: stamped onto a report assembled
    from stored pages, whose own numbering could not know where they would land."""
    _, plt = matplotlib(report=True)
    from matplotlib.backends.backend_pdf import PdfPages

    with PdfPages(path) as pdf:
        for k, (w, h) in enumerate(sizes, 1):
            fig = plt.figure(figsize=(w, h))
            fig.patch.set_alpha(0.0)
            fig.text(1 - 0.3 / w, 1 - 0.25 / h, f"page {k} of {len(sizes)}", fontsize=7,
                     color="0.35", ha="right")
            pdf.savefig(fig, transparent=True)
            plt.close(fig)


def draw_figures(figures) -> list:
    """Each figure drawn on its own matplotlib figure, LaTeX-column sized. Made by pyplot (a
    notebook shows them, ``fig.savefig`` writes them) and closed in pyplot at once: nothing
    stays open, so a loop over many fits' figures raises no "more than 20 figures" warning
    and frees them when the caller drops them."""
    matplotlib()
    import matplotlib.pyplot as plt

    out = []
    for spec in figures:
        fig, ax = plt.subplots(figsize=COLUMN)
        draw(ax, spec)
        ax.set_title(spec.caption or spec.name, fontsize="small")
        plt.close(fig)
        out.append(fig)
    return out


def write_figures(figures, folder: str | os.PathLike, prefix: str, fmt: str = "pdf") -> list[str]:
    """Each figure on its own, LaTeX-column sized, for a lab report: ``PREFIX_NAME.FMT``
    (300 dpi: a PNG, or a dense scatter drawn as an image, prints sharp)."""
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt}: choose one of {', '.join(FORMATS)}")
    _, plt = matplotlib()
    os.makedirs(folder, exist_ok=True)
    written = []
    for spec in figures:
        fig, ax = plt.subplots(figsize=COLUMN)
        draw(ax, spec)
        target = os.path.join(os.fspath(folder), f"{prefix}_{spec.name}.{fmt}")
        try:
            with atomic_path(target) as tmp:
                fig.savefig(tmp, format=fmt, bbox_inches="tight", dpi=300)   # print quality
        except (RuntimeError, OSError) as e:
            plt.close(fig)
            hint = "; --format pgf needs a LaTeX installation (xelatex): use pdf or svg" \
                if fmt == "pgf" else ""
            raise InputError(f"{target}: cannot write the {fmt} figure ({e}){hint}") from None
        plt.close(fig)
        written.append(target)
    return written
