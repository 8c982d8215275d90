"""Figures and tables as plain data, and the figure builders every experiment shares.

Experiments return :class:`Figure` and :class:`Table` objects; only :mod:`heli_id.report.pdf`
draws them (matplotlib). The builders here turn fit results into figures: the data with the
simulated model and the residuals with their tests (``simulation_figures``), and the cost
along each parameter (``cost_figures``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np


@dataclass
class Series:
    x: Sequence[float]
    y: Sequence[float]
    label: str = ""
    style: str = "line"          # line | points | step | errorbar | dashed | poles (×) | zeros (○)
    yerr: Sequence[float] | None = None
    color: str | None = None     # a matplotlib colour ("C2"): the same model, the same colour


@dataclass
class Figure:
    """A figure as data: axes labels carry units; ``band`` draws ±band lines (99 % bands)."""

    name: str
    xlabel: str
    ylabel: str
    series: list[Series]
    caption: str = ""
    band: float | None = None
    kind: str = "xy"             # xy | stem
    xscale: str = "linear"       # linear | log
    yscale: str = "linear"
    ylim: tuple[float, float] | None = None


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list[Any]] = field(default_factory=list)


def cost_figures(curves, units: dict[str, str] | None = None,
                 records: dict[str, str] | None = None) -> list[Figure]:
    """The cost along each parameter (quality.md), with the 1-σ and 95 % levels;
    ``curves`` is a :class:`heli_id.fitting.profiles.CostCurves`, ``units`` the parameters'
    units, ``records`` the record a per-record parameter (``B_elev[1]``) belongs to."""
    figs = []
    units, records = units or {}, records or {}
    for name, (g, d) in curves.curves.items():
        unit = units.get(name) or units.get(name.split("[")[0], "")
        where = f" ({records[name]})" if name in records else ""
        figs.append(Figure(f"profile_{name}", f"{name} [{unit}]" if unit else name,
                           "Δ cost / s² [1]",
                           [Series(g, d, curves.kind or "cost"),
                            Series([g[0], g[-1]], [1.0, 1.0], "1 σ", "dashed"),
                            Series([g[0], g[-1]], [3.84, 3.84], "95 %", "dashed")],
                           caption=f"cost along {name}{where}: {curves.kind}",
                           # the region that tells the uncertainty: the 1-σ and 95 % levels
                           ylim=(0.0, 12.0) if np.nanmax(np.asarray(d, float)) > 12 else None))
    return figs


def correlation_figures(name: str, tests: dict[str, Any], input_name: str) -> list[Figure]:
    """Residual autocorrelation and input-residual cross-correlation stems, 99 % bands."""
    ac = tests["autocorrelation"]

    def verdict(t):                      # the joint test the warnings come from
        return f"joint test p = {t['p_value']:.2g}: {'passed' if t['p_value'] > 0.01 else 'failed'}"
    figs = [Figure(f"{name}_autocorrelation", "lag [samples]", "residual autocorrelation [1]",
                   [Series(ac["lags"], ac["rho"], "ρ(k)")], band=ac["band99"], kind="stem",
                   caption=f"residual autocorrelation, 99 % band ({verdict(ac)})")]
    if "cross_correlation" in tests:
        cc = tests["cross_correlation"]
        figs.append(Figure(f"{name}_crosscorrelation", "lag [samples]",
                           "input-residual correlation [1]", [Series(cc["lags"], cc["r"], "r(k)")],
                           band=cc["band99"], kind="stem",
                           caption=f"cross-correlation of residuals with {input_name}, 99 % band "
                                   f"({verdict(cc)})"))
    return figs


def simulation_figures(name: str, traces, check, ylabel: str, yunit: str,
                       input_name: str, kind: str = "simulation") -> list[Figure]:
    """Data with the simulated fit and the residuals of every trace, then the residual tests
    (``traces``: :class:`heli_id.fitting.residuals.Trace`; ``check``: their
    :class:`heli_id.fitting.residuals.SimulationCheck`; ``kind``: what the model's trace is,
    when not a simulation of the whole record)."""
    figs = []
    unit = f" [{yunit}]" if yunit else ""
    for k, (tr, fp) in enumerate(zip(traces, check.fit_percent)):
        lab = tr.label or (f"record {k + 1}" if len(traces) > 1 else "record")
        figs.append(Figure(f"{name}_fit{k + 1}", "t [s]", f"{ylabel}{unit}",
                           [Series(tr.t, tr.y, "measured", "line"),
                            Series(tr.t, tr.yhat, "simulated model" if kind == "simulation"
                                   else "model predictions", "dashed")],
                           caption=f"{lab}: measured and simulated (fit {fp:.1f} %, {kind})"))
        figs.append(Figure(f"{name}_residuals{k + 1}", "t [s]", f"residual{unit}",
                           [Series(tr.t, np.asarray(tr.y) - np.asarray(tr.yhat), "residual")],
                           caption=f"residuals: {lab}"))
    return figs + correlation_figures(name, check.tests, input_name)


def pole_zero_figure(name: str, poles, zeros=(), caption: str = "", pole_label: str = "poles",
                     zero_label: str = "zeros", extra: Sequence[Series] = ()) -> Figure:
    """A continuous-time pole-zero map, drawn as control texts do: × for poles, ○ for zeros."""
    p, z = np.asarray(poles, complex), np.asarray(zeros, complex)
    series = [Series(p.real, p.imag, pole_label, "poles")]
    if z.size:
        series.append(Series(z.real, z.imag, zero_label, "zeros"))
    return Figure(name, "Re s [1/s]", "Im s [rad/s]", series + list(extra), caption=caption)
