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


def matplotlib(report: bool = False):
    """(matplotlib, pyplot) on the Agg backend in the house style (``report``: the reports'
    font embedding)."""
    import matplotlib as mpl

    mpl.use("Agg", force=True)
    mpl.rcParams.update(RC)
    if report:
        mpl.rcParams.update(REPORT_RC)
    import matplotlib.pyplot as plt

    return mpl, plt
