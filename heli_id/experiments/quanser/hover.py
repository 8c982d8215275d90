"""Quanser hover → V_hover, K_f and, from the geometry, J_p, J_e, J_lambda, K1, K2, K3
(and V_s0 when the dead band V_dz is known).

A log of steady hover (columns ``v_f``, ``v_b``, ``elev``, ``pitch``): the settled part (the
last fraction ``--tail``, where the elevation no longer drifts) is averaged. At pitch p and
elevation e the applied voltages balance gravity, Vs·cos p = V_hover·cos e, so the hover
voltage is V_hover = mean(Vs·cos p / cos e): the voltage a controller applies at p = e = 0.
It includes the thrust dead band of both motors; the point-mass balance voltage is
V_s0 = V_hover − 2·V_dz (= −L2/L3, thrust beyond the dead band), given when ``V_dz`` is known
(``elevation-static`` with a dead-band model), else taken as V_hover with a warning. With the
geometry, Vs0 = −L2/L3 gives Kf = −g·(mc·lc − 2·mp·lh)/(lh·Vs0), the point-mass inertias
Jp = 2·mp·lp², Je = mc·lc² + 2·mp·lh², Jλ = mc·lc² + 2·mp·(lh² + lp²) (from the geometry
alone: no standard error), and K1 = lp·Kf/Jp, K2 = lh·Kf/Je, K3 = −lh·Kf·Vs0/Jλ (check
figures: Vs0 = 7.5 V gives Kf ≈ 0.133 N/V, 6.5 V gives 0.1537 N/V with the course geometry).

Standard error of V_hover: the block-mean scatter of the settled samples; where a signal does
not move at all in the settled part (a noise-free log, a quiet closed loop) its recorded
resolution (quantum, or the last decimal as logged) enters as a uniform error q/√12; and the
uncertainty of e_offset (and V_dz) is propagated. K_f, K1–K3 carry V_s0's; the geometry is
taken as exact unless its files carry standard errors.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Option, ParamSpec,
                                      propagate_upstream)
from heli_id.experiments.quanser.common import (elevation, encoder_quantum, geometry,
                                                geometry_parameters, voltages)
from heli_id.solvers.signals.noise import resolution
from heli_id.solvers.uncertainty import block_mean_se, delta_method, jacobian
from heli_id.io.params import Parameter
from heli_id.models import quanser
from heli_id.report.figures import Figure, Series

DERIVED = ("K_f", "J_p", "J_e", "J_lambda", "K1", "K2", "K3")


def hover_voltage(vs, p, e, k: int, quanta=None) -> tuple[float, float, np.ndarray]:
    """V_hover = mean(Vs·cos p / cos e) over samples k…, its standard error (block means, and
    the resolution of any signal that does not move there: ``quanta`` {"vs", "p", "e"}, else
    the signals' own), and the samples."""
    vt = vs[k:] * np.cos(p[k:]) / np.cos(e[k:])
    v = float(vt.mean())
    var = block_mean_se(vt) ** 2 if np.ptp(vt) > 0 else 0.0
    grads = {"vs": float(np.mean(np.cos(p[k:]) / np.cos(e[k:]))),
             "p": float(-v * np.mean(np.tan(p[k:]))), "e": float(v * np.mean(np.tan(e[k:])))}
    for name, x in (("vs", vs), ("p", p), ("e", e)):
        if np.ptp(x[k:]) == 0:      # not dithered: its resolution does not average out
            q = (quanta or {}).get(name, resolution(x))
            var += (grads[name] * q / math.sqrt(12)) ** 2
    return v, math.sqrt(var), vt


class Hover(Experiment):
    name = "hover"
    rig_kind = "quanser"
    summary = "hover voltage, K_f and the point-mass gains"
    listing = 90                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "hover": ("heli-id fit hover {Q}hover.csv --params offset.toml -o hover.toml",
                  ("offset",)),
    }
    table_columns = ("t", "elev")
    options = (Option("tail", float, 0.5, "fraction at the end of the log taken as settled"),
               Option("encoder_zero", str, "table", "where the elevation encoder reads 0: on the "
                      "table (the Quanser default; e_offset from encoder-offset is needed) or at "
                      "the horizontal", choices=("table", "horizontal")))

    def needs(self, options):
        return ("e_offset",) if options["encoder_zero"] == "table" else ()

    def uses(self, options):
        return ("e_offset", "V_dz") + quanser.GEOMETRY_KEYS

    def missing_hint(self, records, options):
        """The other way out, and how to tell which applies from the log itself."""
        seen = ""
        rec = records[0] if len(records) == 1 else None
        if rec is not None and rec.has("elev") and rec.n >= 2:
            e = rec.signal("elev")[int((1 - options["tail"]) * rec.n):]
            if e.size and np.all(np.isfinite(e)):
                m = float(np.mean(e))
                seen = (f"; this log's settled elevation reads {m:+.2f} rad, "
                        + ("as if zeroed at the horizontal" if abs(m) < 0.2 else
                           "as if zeroed on the table" if 0.3 < m < 0.7 else
                           "neither: check the log is a hover"))
        return ("; or, if the elevation encoder reads 0 with the arm horizontal, give "
                "--encoder-zero horizontal (at hover the logged elevation is ≈ 0 rad when "
                f"zeroed at the horizontal, ≈ +0.5 rad when zeroed on the table){seen}")

    def gives(self, options):
        return tuple(ParamSpec(k, quanser.UNITS[k], k) for k in ("V_hover", "V_s0") + DERIVED)

    def _fit(self, records, upstream, options, init):
        rec = self.one_record(records, "hover log")
        rec.require_samples(20, "a hover average")
        vf, vb = voltages(rec)
        p = rec.signal("pitch") if rec.has("pitch") else np.zeros(rec.n)
        k = int((1 - options["tail"]) * rec.n)

        def estimate(vals):
            e = rec.signal("elev") + vals["e_offset"]
            return np.array([hover_voltage(vf + vb, p, e, k)[0]])
        e = elevation(rec, upstream) if options["encoder_zero"] == "table" else rec.signal("elev")
        if np.max(np.abs(e[k:])) > math.radians(30):
            raise InputError(f"{rec.label}: the elevation is {math.degrees(np.mean(e[k:])):.1f}° "
                             "in the settled part (e_offset applied): not a hover (is --tail "
                             "within the settled part?)")
        quanta = {"e": encoder_quantum(rec, "elev"),
                  "p": encoder_quantum(rec, "pitch") if rec.has("pitch") else 0.0}
        vh, vh_se, _ = hover_voltage(vf + vb, p, e, k, quanta)
        up = {k_: upstream.get(k_) for k_ in ("e_offset",)
              if k_ in upstream and options["encoder_zero"] == "table"}
        if up:
            vh_se = math.hypot(vh_se, math.sqrt(propagate_upstream(estimate, up)[0, 0]))
        params = {"V_hover": Parameter(vh, "V", vh_se, self.name)}
        warns, notes = [], []
        if "V_dz" in upstream:
            dz = upstream.get("V_dz")
            vs0, vs0_se = vh - 2 * dz.value, math.hypot(vh_se, 2 * (dz.stderr or 0.0))
            params["V_s0"] = Parameter(vs0, "V", vs0_se, self.name)
        else:
            vs0, vs0_se = vh, vh_se
            static = [k for k in ("V_s0", "e_c") if k in upstream
                      and upstream.get(k).experiment == "elevation-static"]
            if static:
                notes.append("no dead band: elevation-static preferred a model without one, so "
                             "K_f and the gains use V_hover as the balance voltage")
            else:
                warns.append("no dead band V_dz given (elevation-static identifies it): K_f and "
                             "the gains assume none, and are low by 2·V_dz/V_hover if the motors "
                             "have one")
        geom = geometry(rec, upstream, needed_by=self.name, required=False)
        if geom is not None:
            params.update(derived(vs0, vs0_se, geom, self.name))
            notes.append("J_p, J_e, J_lambda, K1, K2, K3 follow from the point-mass model of the "
                         "geometry (both lab reports found it inaccurate: compare with "
                         "flight-dynamics); the inertias and K3 = L2/J_lambda come from the "
                         "geometry alone and have no standard error")
        else:
            notes.append("no geometry given (l_c, l_h, l_p, m_c, m_p): only the hover voltage "
                         "is identified")
        diags = {"settled_from_s": float(rec.signal("t")[k]) if rec.has("t") else k,
                 "mean_elev_deg": math.degrees(float(np.mean(e[k:]))),
                 "mean_pitch_deg": math.degrees(float(np.mean(p[k:])))}
        t = rec.signal("t") if rec.has("t") else np.arange(rec.n)
        figs = [Figure("hover", "t [s]", "Vs·cos p / cos e [V]",
                       [Series(t, (vf + vb) * np.cos(p) / np.cos(e), "instantaneous"),
                        Series([t[k], t[-1]], [vh, vh], "settled mean", "dashed")],
                       caption="hover voltage")]
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                warnings=warns, notes=notes,
                                figures=figs, upstream_used=self.upstream_used(upstream, options))


def derived(vs0: float, vs0_se: float, geom, experiment: str) -> dict[str, Parameter]:
    """K_f from V_s0 and the geometry, the point-mass inertias (geometry only: no standard
    error) and K1, K2, K3 (with V_s0's), and the geometry itself."""
    def core(x):
        kf = quanser.kf_from_hover(x[0], geom, geom["g"])
        vals = quanser.complete({**geom, "K_f": kf})
        gk = quanser.gains(vals)
        return np.array([kf, vals["J_p"], vals["J_e"], vals["J_lambda"], gk["K1"], gk["K2"],
                         gk["K3"]])
    v, cov = delta_method(core, [vs0], [[vs0_se ** 2]], steps=[1e-7 * vs0])
    se = np.sqrt(np.diag(cov))
    # what does not depend on the data (the inertias; K3 = L2/Jλ, in which Kf·Vs0 cancels)
    # comes from the geometry alone and has no standard error
    data = np.abs(jacobian(core, [vs0], steps=[1e-7 * vs0])[:, 0]) * vs0 > 1e-9 * np.abs(v)
    out = {key: Parameter(float(val), quanser.UNITS[key], float(s) if dep else None, experiment)
           for key, val, s, dep in zip(DERIVED, v, se, data)}
    return {**out, **geometry_parameters(geom, experiment)}
