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
    "pdf.fonttype": 42,
    "svg.fonttype": "none",
    "figure.dpi": 150,
}


def matplotlib():
    import matplotlib as mpl

    mpl.use("Agg", force=True)
    mpl.rcParams.update(RC)
    import matplotlib.pyplot as plt

    return mpl, plt
