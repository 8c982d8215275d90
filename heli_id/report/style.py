"""One figure style: sizes that fit a LaTeX column (3.4 in) or page (7 in), labelled axes
with units, no titles that duplicate captions, vector output."""

from __future__ import annotations

COLUMN = (3.4, 2.4)
PAGE = (7.0, 3.2)
A4 = (8.27, 11.69)

RC = {
    "font.size": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "lines.linewidth": 1.0,
    "lines.markersize": 3,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "pdf.fonttype": 42,         # the stand-alone figures: TrueType, as publishers ask
    "svg.fonttype": "none",
    "figure.dpi": 150,
}


# The reports embed Type 3 fonts: subsetting TrueType (Type 42) fonts is a third of a
# report's cost, and a report is read and printed, not edited by a publisher.
REPORT_RC = {"pdf.fonttype": 3}


class Figures:
    """What the drawing code used of pyplot, without pyplot: figures on a canvas of their own
    (the PDF backend draws them through ``savefig``), not registered anywhere, so closing one
    is letting it go. pyplot's import, its backend selection and its figure manager are a
    tenth of a small report's cost, and a report never shows a window."""

    @staticmethod
    def figure(figsize):
        from matplotlib.figure import Figure

        return Figure(figsize=figsize)

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, squeeze: bool = True):
        fig = Figures.figure(figsize)
        return fig, fig.subplots(nrows, ncols, squeeze=squeeze)

    @staticmethod
    def close(fig) -> None:
        """Nothing holds the figure: dropping the caller's reference frees it."""


def matplotlib(report: bool = False):
    """(matplotlib, :class:`Figures`) in the house style, on the Agg backend should pyplot be
    imported later (``report``: the reports' font embedding)."""
    import matplotlib as mpl

    mpl.use("Agg", force=True)
    mpl.rcParams.update(RC)
    if report:
        mpl.rcParams.update(REPORT_RC)
    return mpl, Figures
