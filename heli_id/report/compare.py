"""The cross-rig comparison (``comparison.pdf``): every parameter of every rig in tables, one
per set of rigs that share their parameters, then one panel with error bars per parameter
that several rigs share. Model coefficients (ARX, transfer functions) stay in the tables:
their meaning depends on each fit's structure. With three or more rigs, a rig that differs
from the others beyond the uncertainty is marked; two rigs are compared with each other (z,
their difference over its standard error)."""

from __future__ import annotations

import math

import numpy as np

from heli_id.io.atomic import atomic_path
from heli_id.report.figures import Table
from heli_id.report.style import A4, matplotlib

COEFFICIENT_PREFIXES = ("arx_", "num_", "den_", "thrust_")
PANELS = (5, 3)            # rows, columns of panels per page


def is_coefficient(name: str) -> bool:
    return name.startswith(COEFFICIENT_PREFIXES) or "_num_" in name or "_den_" in name


def _cell(v: float, s: float) -> str:
    return f"{v:.5g} ± {s:.2g}" if s else f"{v:.5g}"


def comparison_tables(table) -> list[Table]:
    """``table``: parameter -> (unit, [(rig, value, stderr)], marked rigs). One table per set
    of rigs, parameters in rows."""
    groups: dict[tuple[str, ...], list[str]] = {}
    for name in sorted(table):
        rigs = tuple(v[0] for v in table[name][1])
        groups.setdefault(rigs, []).append(name)
    out = []
    for rigs, names in sorted(groups.items(), key=lambda g: (-len(g[0]), g[0])):
        cols = ["parameter", "unit"] + list(rigs) + (["z"] if len(rigs) == 2 else [])
        rows = []
        for n in names:
            unit, vals, marked = table[n]
            row = [n, unit] + [_cell(v, s) + (" *" if r in marked else "") for r, v, s in vals]
            if len(rigs) == 2:
                (_, a, sa), (_, b, sb) = vals
                se = math.hypot(sa, sb)
                row.append(f"{abs(a - b) / se:.1f}" if se > 0 else "")
            rows.append(row)
        title = "rig " + rigs[0] if len(rigs) == 1 else "rigs " + ", ".join(rigs)
        out.append(Table(title, cols, rows))
    return out


def comparison_pdf(table, path) -> None:
    """Tables of every parameter, then the panels of the parameters several rigs share."""
    _, plt = matplotlib(report=True)
    from matplotlib.backends.backend_pdf import PdfPages

    from heli_id.report.pdf import table_blocks, text_pages

    shared = [n for n in sorted(table) if len(table[n][1]) > 1 and not is_coefficient(n)]
    notes = ["* differs from the other rigs beyond 3 combined standard errors (three or more "
             "rigs); z: the difference of two rigs over its standard error.",
             f"{len(table)} parameters; panels below for the {len(shared)} that several rigs "
             "share (model coefficients only in the tables)."]
    per_page = PANELS[0] * PANELS[1]
    with atomic_path(path) as tmp:
        with PdfPages(tmp, metadata={"Creator": "heli-id", "Title": "rig comparison"}) as pdf:
            text_pages(pdf, plt, "heli-id: rig comparison",
                       [("Reading the tables", notes)] + table_blocks(comparison_tables(table)))
            for k in range(0, len(shared), per_page):
                fig, axes = plt.subplots(*PANELS, figsize=A4, squeeze=False)
                for ax, name in zip(axes.ravel(), shared[k:k + per_page] + [None] * per_page):
                    if name is None:
                        ax.axis("off")
                        continue
                    _panel(ax, name, *table[name])
                fig.subplots_adjust(left=0.08, right=0.98, top=0.97, bottom=0.05, hspace=0.55,
                                    wspace=0.45)
                pdf.savefig(fig)
                plt.close(fig)


def _panel(ax, name, unit, vals, marked) -> None:
    x = np.arange(len(vals))
    for xi, (rig, v, s) in zip(x, vals):
        ax.errorbar([xi], [v], yerr=[s], fmt="o", ms=3, capsize=2,
                    color="C3" if rig in marked else "C0")
    ax.set_xticks(x, [r + (" *" if r in marked else "") for r, _, _ in vals], fontsize=6,
                  rotation=30 if len(vals) > 3 else 0)
    ax.set_xlim(-0.5, len(vals) - 0.5)
    ax.set_ylabel(f"{name} [{unit}]" if unit and unit != "1" else name, fontsize=7)
    ax.yaxis.get_major_formatter().set_useOffset(False)
    ax.tick_params(labelsize=6)
