"""The cross-rig comparison (``comparison.pdf``): every parameter of every rig in tables, one
per set of rigs that share their parameters, then one panel with error bars per parameter
that several rigs share. Model coefficients (ARX, transfer functions) stay in the tables:
their meaning depends on each fit's structure. With three or more rigs, a rig that differs
from the others beyond the uncertainty is marked; two rigs are compared with each other (z,
their difference over its standard error, and in per cent, over each panel). Every rig of a
panel shares its y axis, which spans each value ± 2 standard errors and at least a fifth of
the largest value, so that a small difference is not drawn as a large one."""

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
    from heli_id.report.document import rounded

    return rounded(v, s)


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


MIN_SPAN = 0.2              # a panel spans at least 20 % of the largest value


def panel_limits(vals) -> tuple[float, float] | None:
    """The y range of one parameter's panel, shared by every rig in it: each value with two
    standard errors either side, and at least ``MIN_SPAN`` of the largest magnitude, so that a
    difference of a per cent does not fill the panel as if it were a factor (an honest axis,
    not one zoomed onto the error bars). None when no value is finite."""
    pts = [(v, s if s is not None and math.isfinite(s) else 0.0) for _, v, s in vals
           if v is not None and math.isfinite(v)]
    if not pts:
        return None
    lo = min(v - 2 * s for v, s in pts)
    hi = max(v + 2 * s for v, s in pts)
    top = max(abs(v) for v, _ in pts)
    span = max(hi - lo, MIN_SPAN * top, 1e-300)
    mid = (lo + hi) / 2
    return mid - 0.55 * span, mid + 0.55 * span


def difference_text(vals) -> str:
    """Two rigs: their difference, relative and in combined standard errors."""
    if len(vals) != 2:
        return ""
    (_, a, sa), (_, b, sb) = vals
    if not all(x is not None and math.isfinite(x) for x in (a, b)):
        return ""
    rel = f"{100 * (b - a) / abs(a):+.1f} %" if a else ""
    se = math.hypot(sa or 0.0, sb or 0.0)
    z = f"z = {abs(b - a) / se:.1f}" if se > 0 and math.isfinite(se) else ""
    return ", ".join(x for x in (rel, z) if x)


def _panel(ax, name, unit, vals, marked) -> None:
    x = np.arange(len(vals))
    for xi, (rig, v, s) in zip(x, vals):
        ax.errorbar([xi], [v], yerr=[s if s is not None and math.isfinite(s) else 0.0],
                    fmt="o", ms=3, capsize=2, color="C3" if rig in marked else "C0")
    ax.set_xticks(x, [r + (" *" if r in marked else "") for r, _, _ in vals], fontsize=6,
                  rotation=30 if len(vals) > 3 else 0)
    ax.set_xlim(-0.5, len(vals) - 0.5)
    lim = panel_limits(vals)
    if lim is not None:
        ax.set_ylim(*lim)
    diff = difference_text(vals)
    if diff:
        ax.set_title(diff, fontsize=6, loc="right")
    ax.set_ylabel(f"{name} [{unit}]" if unit and unit != "1" else name, fontsize=7)
    ax.yaxis.get_major_formatter().set_useOffset(False)
    ax.tick_params(labelsize=6)
