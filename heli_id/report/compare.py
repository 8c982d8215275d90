"""The cross-rig comparison: every parameter across rigs with its error bar, rigs that differ
from the rest beyond their uncertainty marked."""

from __future__ import annotations

import numpy as np

from heli_id.io.atomic import atomic_path
from heli_id.report.style import A4, matplotlib


def comparison_pdf(table, path) -> None:
    """``table``: parameter -> (unit, [(rig, value, stderr)], marked rigs)."""
    _, plt = matplotlib()
    from matplotlib.backends.backend_pdf import PdfPages

    names = sorted(table)
    per_page = 6
    with atomic_path(path) as tmp:
        with PdfPages(tmp, metadata={"Creator": "heli-id", "Title": "rig comparison"}) as pdf:
            for k in range(0, max(len(names), 1), per_page):
                chunk = names[k:k + per_page]
                fig, axes = plt.subplots(len(chunk), 1, figsize=(A4[0], A4[1] * len(chunk) / 6.5),
                                         squeeze=False)
                for ax, name in zip(axes[:, 0], chunk):
                    unit, vals, marked = table[name]
                    rigs = [v[0] for v in vals]
                    x = np.arange(len(rigs))
                    y = np.array([v[1] for v in vals])
                    e = np.array([v[2] for v in vals])
                    colors = ["C3" if r in marked else "C0" for r in rigs]
                    for xi, yi, ei, c in zip(x, y, e, colors):
                        ax.errorbar([xi], [yi], yerr=[ei], fmt="o", color=c, capsize=3)
                    ax.set_xticks(x, [r + (" *" if r in marked else "") for r in rigs])
                    ax.set_ylabel(f"{name} [{unit}]")
                    ax.set_xlim(-0.5, len(rigs) - 0.5)
                axes[0, 0].set_title("* differs from the other rigs beyond the uncertainty",
                                     loc="right", fontsize=8, style="italic")
                fig.tight_layout()
                pdf.savefig(fig)
                plt.close(fig)
