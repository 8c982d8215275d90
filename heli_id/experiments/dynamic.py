"""What the dynamic CE150 experiments share: turning records into grey-box problems over the
one model definition, data-driven scans for starting values, and the figures and residual
diagnostics of a simulation fit."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Figure, Series
from heli_id.fitting.residuals import fit_percent, residual_report
from heli_id.io.records import Record
from heli_id.models import ce150

AXIS = {"elev": (0, "y_elev", "k_elev", "y_elev0"), "azim": (1, "y_azim", "k_azim", "y_azim0")}


def check_uniform(rec: Record, minimum: int = 50) -> np.ndarray:
    t = rec.signal("t")
    rec.require_samples(minimum, "a dynamic fit")
    d = np.diff(t)
    if np.max(np.abs(d - d.mean())) > 1e-3 * d.mean():
        i = int(np.argmax(np.abs(d - d.mean()))) + 1
        raise InputError(f"{rec.label}: column 't', {rec.line_of(i)}: the record is not "
                         "uniformly sampled (dynamic fits integrate at the sample time)")
    return t


def input_signal(rec: Record, name: str, default: float | None = None) -> np.ndarray:
    """A command as a column, or a constant level from the metadata (``--set u1=…``)."""
    if rec.has(name):
        return rec.signal(name)
    if name in rec.meta or default is not None:
        return np.full(rec.n, rec.meta_float(name, default))
    raise InputError(f"{rec.label}: needs the command '{name}' as a column or as metadata "
                     f"(--set {name}=VALUE)")


def measured_output(rec: Record, axis: str, vals: dict[str, float], needed_by: str):
    """(y [N], values with the calibration to fit in): raw MU through k, y0, or a calibrated
    angle column fitted with k = 1, y0 = 0 (residuals in rad)."""
    _, raw, k, y0 = AXIS[axis]
    v = dict(vals)
    if rec.has(raw):
        for key in (k, y0):
            if key not in v:
                if key == "y_azim0":
                    v[key] = 0.0
                    continue
                raise InputError(f"{needed_by} needs parameter '{key}' for the raw column "
                                 f"'{raw}': give the sensor calibration with --params")
        return rec.signal(raw), v, "MU"
    if rec.has(axis):
        v[k], v[y0] = 1.0, 0.0
        return rec.signal(axis), v, "rad"
    raise InputError(f"{rec.label}: missing column '{raw}' or '{axis}'")


def angle(y: np.ndarray, axis: str, v: dict[str, float]) -> np.ndarray:
    _, _, k, y0 = AXIS[axis]
    return (y - v[y0]) / v[k]


def upstream_stderrs(upstream, keys) -> dict[str, float]:
    """Standard errors of the upstream parameters a fit holds fixed (for propagation)."""
    out = {}
    for k in keys:
        if k in upstream and upstream.get(k).stderr:
            out[k] = float(upstream.get(k).stderr)
    return out


def settled_value(x: np.ndarray, frac: float = 0.2) -> float:
    return float(np.mean(x[-max(int(frac * x.size), 10):]))


def noise_level(x: np.ndarray) -> float:
    d = np.diff(x)
    s = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2)
    v = np.unique(np.round(x, 12))
    q = float(np.min(np.diff(v))) if v.size > 1 else 0.0
    return max(s, q / math.sqrt(12), 1e-12)


def simulate_cost(vals, t, U, x0, config, y, which: int) -> float:
    _, Y = ce150.simulate(vals, t, U, x0=x0, config=config, substeps=1)
    e = Y[:, which] - y
    return float(e @ e) if np.all(np.isfinite(e)) else float("inf")


def profile_figures(fit, units: dict[str, str] | None = None) -> list[Figure]:
    """The cost along each parameter (quality.md), with the 1-σ and 95 % levels."""
    figs = []
    for name, (g, d) in fit.profiles.items():
        unit = (units or {}).get(name.split("[")[0], "")
        figs.append(Figure(f"profile_{name}", f"{name} [{unit}]" if unit else name,
                           "Δ cost / s² [1]",
                           [Series(g, d, fit.profile_kind or "cost"),
                            Series([g[0], g[-1]], [1.0, 1.0], "1 σ", "dashed"),
                            Series([g[0], g[-1]], [3.84, 3.84], "95 %", "dashed")],
                           caption=f"cost along {name}: {fit.profile_kind}"))
    return figs


def fit_figures(name: str, records, ylabel: str, yunit: str, inputs: Sequence[str],
                fit) -> tuple[list[Figure], dict[str, Any], list[str]]:
    """Data with the simulated fit, residuals, residual autocorrelation and input
    cross-correlation; fit % per record (simulation) and the residual tests."""
    figs, diags, warns = [], {"fit_percent_records": []}, []
    allres = []
    for k, rec in enumerate(records):
        t, y, yhat, u = rec
        fp = fit_percent(y, yhat)
        diags["fit_percent_records"].append(fp)
        lab = f" ({k + 1})" if len(records) > 1 else ""
        figs.append(Figure(f"{name}_fit{k + 1}", "t [s]", f"{ylabel} [{yunit}]",
                           [Series(t, y, "measured", "line"), Series(t, yhat, "simulated model",
                                                                     "dashed")],
                           caption=f"record{lab}: measured and simulated (fit {fp:.1f} %, "
                                   "simulation)"))
        figs.append(Figure(f"{name}_residuals{k + 1}", "t [s]", f"residual [{yunit}]",
                           [Series(t, y - yhat, "residual")], caption=f"residuals{lab}"))
        allres.append((y - yhat, u))
    e = np.concatenate([a for a, _ in allres])
    u = np.concatenate([b for _, b in allres]) if all(b is not None for _, b in allres) else None
    if u is not None and np.ptp(u) == 0:
        u = None
    rr = residual_report(e, u)
    ac = rr["autocorrelation"]
    figs.append(Figure(f"{name}_autocorrelation", "lag [samples]", "residual autocorrelation [1]",
                       [Series(ac["lags"], ac["rho"], "ρ(k)")], band=ac["band99"], kind="stem",
                       caption="residual autocorrelation with the 99 % band"))
    if "cross_correlation" in rr:
        cc = rr["cross_correlation"]
        figs.append(Figure(f"{name}_crosscorrelation", "lag [samples]",
                           "input-residual correlation [1]", [Series(cc["lags"], cc["r"], "r(k)")],
                           band=cc["band99"], kind="stem",
                           caption=f"cross-correlation of residuals with {inputs[0]}, 99 % band"))
    figs.extend(profile_figures(fit, dict(zip(fit.names, fit.units))))
    diags["fit_percent"] = float(np.mean(diags["fit_percent_records"]))
    diags["fit_percent_kind"] = "simulation"
    diags["residual_whiteness_p"] = ac["p_value"]
    diags["residual_acf_outside_99"] = ac["outside"]
    if "cross_correlation" in rr:
        diags["input_residual_p"] = rr["cross_correlation"]["p_value"]
    warns.extend(rr["warnings"])
    return figs, diags, warns
