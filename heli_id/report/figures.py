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
    x2: tuple[str, float] | None = None   # a second x axis on top: (label, its units per x unit)
    vlines: Sequence[tuple[float, str]] = ()   # vertical marks: (x, label)


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list[Any]] = field(default_factory=list)


def cost_figures(curves, units: dict[str, str] | None = None,
                 records: dict[str, str] | None = None) -> list[Figure]:
    """The cost along each parameter (quality.md), with the 1-σ and 95 % levels;
    ``curves`` is a :class:`heli_id.solvers.profiles.CostCurves`, ``units`` the parameters'
    units, ``records`` the record a per-record parameter (``B_elev[1]``) belongs to."""
    figs = []
    units, records = units or {}, records or {}
    for name, (g, d) in curves.curves.items():
        unit = units.get(name) or units.get(name.split("[")[0], "")
        where = f" ({records[name]})" if name in records else ""
        w, se = curves.widths.get(name), curves.stderr.get(name)
        said = curves.kind
        if w is not None:               # a slice: over its own curvature, beside the error
            said = (f"slice, the others held at the estimate, over ±3 of its own half-width "
                    f"{w:.2g} (Δ = 1 there); the published standard error {se:.2g} is the "
                    "profile's (the others re-fitted)" + (": wider, as the parameter is "
                                                          "correlated with others"
                                                          if se and se > 1.5 * w else ""))
        figs.append(Figure(f"profile_{name}", f"{name} [{unit}]" if unit else name,
                           "Δ cost / s² [1]",
                           [Series(g, d, "slice" if w is not None else curves.kind or "cost"),
                            Series([g[0], g[-1]], [1.0, 1.0], "1 σ", "dashed"),
                            Series([g[0], g[-1]], [3.84, 3.84], "95 %", "dashed")],
                           caption=f"cost along {name}{where}: {said}",
                           # the region that tells the uncertainty: the 1-σ and 95 % levels
                           ylim=(0.0, 12.0) if np.nanmax(np.asarray(d, float)) > 12 else None))
    return figs


def _verdict(t) -> str:
    return f"p = {t['p_value']:.2g}: {'passed' if t['p_value'] > 0.01 else 'failed'}"


def correlation_figures(name: str, tests: dict[str, Any], input_name: str,
                        dt: float | None = None) -> list[Figure]:
    """Residual autocorrelation (to twice the residuals' correlation length, whatever the
    sample rate) and input-residual cross-correlation, each with its 99 % band and a caption
    saying what the band and the joint test each show; lags in seconds (``dt``: the sample
    time) with samples on a second axis."""
    ac = tests["autocorrelation"]
    lags, rho = ac.get("figure_lags", ac["lags"]), ac.get("figure_rho", ac["rho"])
    ell = ac.get("correlation_length")
    sec = dt is not None and dt > 0

    def axis(k):
        return [x * dt for x in k] if sec else list(k)
    xl, x2 = ("lag [s]", ("lag [samples]", 1.0 / dt)) if sec else ("lag [samples]", None)
    many = len(lags) > 60
    said = "" if ell is None else (f"its correlation length {ell} samples"
                                   + (f" = {ell * dt:.3g} s" if sec else "") + "; ")
    figs = [Figure(f"{name}_autocorrelation", xl, "residual autocorrelation [1]",
                   [Series(axis(lags), rho, "ρ(k)")],
                   band=ac["band99"], kind="xy" if many else "stem", x2=x2,
                   caption=f"residual autocorrelation to twice {said or 'the first lags; '}"
                           f"dotted: 99 % band of white noise; whiteness test on the first "
                           f"{len(ac['lags'])} lags {_verdict(ac)}")]
    if "cross_correlation" in tests:
        cc = tests["cross_correlation"]
        out = int(cc.get("outside", 0))
        figs.append(Figure(f"{name}_crosscorrelation", xl, "input-residual correlation [1]",
                           [Series(axis(cc["lags"]), cc["r"], "r(k)")], band=cc["band99"],
                           kind="stem", x2=x2,
                           caption=f"residuals against {input_name}: dotted, one lag's 99 % band "
                                   f"if they were white and independent ({out} of "
                                   f"{len(cc['lags'])} lags outside); joint test, weighing the "
                                   f"lags by {input_name}'s own correlation, {_verdict(cc)}"))
    return figs


def simulation_figures(name: str, traces, check, ylabel: str, yunit: str,
                       input_name: str, kind: str = "simulation") -> list[Figure]:
    """Data with the simulated fit and the residuals of every trace, then the residual tests
    (``traces``: :class:`heli_id.solvers.residuals.Trace`; ``check``: their
    :class:`heli_id.solvers.residuals.SimulationCheck`; ``kind``: what the model's trace is,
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
    dt = float(np.median(np.diff(traces[0].t))) if len(traces[0].t) > 1 else None
    return figs + correlation_figures(name, check.tests, input_name, dt)


def pole_zero_figure(name: str, poles, zeros=(), caption: str = "", pole_label: str = "poles",
                     zero_label: str = "zeros", extra: Sequence[Series] = ()) -> Figure:
    """A continuous-time pole-zero map, drawn as control texts do: × for poles, ○ for zeros."""
    p, z = np.asarray(poles, complex), np.asarray(zeros, complex)
    series = [Series(p.real, p.imag, pole_label, "poles")]
    if z.size:
        series.append(Series(z.real, z.imag, zero_label, "zeros"))
    return Figure(name, "Re s [1/s]", "Im s [rad/s]", series + list(extra), caption=caption,
                  vlines=[(0.0, "imaginary axis: stable to its left")])


def _db(x):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > 0, 20 * np.log10(np.where(x > 0, x, 1.0)), np.nan)


def bode_figures(name: str, freq_hz, G, stderr, models=(), *, title: str = "",
                 coherence=None, k: float = 3.0, unit: str = "") -> list[Figure]:
    """Bode magnitude and phase of a measured frequency response with its band (± ``k``
    standard errors of the complex estimate; the phase band is asin(k·se/|G|)), the models'
    responses over it (``models``: (label, freq_hz, complex response)), and the coherence
    when given. ``unit``: the gain's unit ([y]/[u]), said on the magnitude axis."""
    f = np.asarray(freq_hz, float)
    G = np.asarray(G, complex)
    se = np.asarray(stderr, float)
    mag = np.abs(G)
    ph = np.degrees(np.unwrap(np.angle(G)))
    dph = np.degrees(np.arcsin(np.clip(k * se / np.where(mag > 0, mag, np.inf), 0, 1)))
    dph = np.where(k * se >= mag, 180.0, dph)
    sparse = f.size <= 80
    data_style = "points" if sparse else "line"
    mag_s = [Series(f, _db(mag), "measured FRF", data_style, color="C0"),
             Series(f, _db(mag + k * se), f"± {k:g} stderr", "dashed", color="C7"),
             Series(f, _db(mag - k * se), "", "dashed", color="C7")]
    ph_s = [Series(f, ph, "measured FRF", data_style, color="C0"),
            Series(f, ph + dph, f"± {k:g} stderr", "dashed", color="C7"),
            Series(f, ph - dph, "", "dashed", color="C7")]
    if not f.size:                               # the models alone
        mag_s, ph_s = [], []
    for i, (label, fm, Gm) in enumerate(models):
        Gm = np.asarray(Gm, complex)
        pm = np.degrees(np.unwrap(np.angle(Gm)))
        if f.size and np.asarray(fm).size:       # the model's phase on the data's branch
            ref = np.interp(np.asarray(fm, float)[0], f, ph)
            pm = pm + 360.0 * np.round((ref - pm[0]) / 360.0)
        mag_s.append(Series(fm, _db(np.abs(Gm)), label, "line", color=f"C{i + 1}"))
        ph_s.append(Series(fm, pm, label, "line", color=f"C{i + 1}"))
    u = f" [dB {unit}]" if unit else " [dB]"
    figs = [Figure(f"{name}_bode_magnitude", "f [Hz]", "magnitude" + u, mag_s, xscale="log",
                   caption=f"{title}: Bode magnitude, measured with its band" +
                           (" and the model" if models else "")),
            Figure(f"{name}_bode_phase", "f [Hz]", "phase [deg]", ph_s, xscale="log",
                   caption=f"{title}: Bode phase")]
    if coherence is not None and f.size:
        figs.append(Figure(f"{name}_coherence", "f [Hz]", "coherence [1]",
                           [Series(f, np.asarray(coherence, float), "γ²", data_style)],
                           xscale="log", ylim=(0.0, 1.05),
                           caption=f"{title}: coherence (1: the output is all explained by "
                                   "the input)"))
    return figs
