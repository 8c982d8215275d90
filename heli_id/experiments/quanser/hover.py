"""Quanser hover → V_s0, K_f and, from the geometry, J_p, J_e, J_lambda, K1, K2, K3.

A log of steady hover (columns ``v_f``, ``v_b``, ``elev``, ``pitch``): the settled part (the
last fraction ``--tail``, where the elevation no longer drifts) is averaged. The point-mass
balance at pitch p and elevation e, Vs·cos p = Vs0·cos e, gives Vs0 = mean(Vs·cos p / cos e);
with the geometry, Vs0 = −L2/L3 gives Kf = −g·(mc·lc − 2·mp·lh)/(lh·Vs0), the point-mass
inertias Jp = 2·mp·lp², Je = mc·lc² + 2·mp·lh², Jλ = mc·lc² + 2·mp·(lh² + lp²), and
K1 = lp·Kf/Jp, K2 = lh·Kf/Je, K3 = −lh·Kf·Vs0/Jλ (check figures: Vs0 = 7.5 V gives
Kf ≈ 0.133 N/V, 6.5 V gives 0.1537 N/V with the course geometry). Standard errors from the
block-mean scatter of Vs0 (the geometry taken as exact unless its files carry stderrs).
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec
from heli_id.report.figures import Figure, Series
from heli_id.fitting.uncertainty import block_mean_se
from heli_id.experiments.quanser.common import (elevation, geometry,
                                                 geometry_parameters, voltages)
from heli_id.io.params import Parameter
from heli_id.models import quanser


class Hover(Experiment):
    name = "hover"
    rig_kind = "quanser"
    table_columns = ("t", "elev")
    options = (Option("tail", float, 0.5, "fraction at the end of the log taken as settled"),)

    def uses(self, options):
        return ("e_offset",) + quanser.GEOMETRY_KEYS

    def gives(self, options):
        return tuple(ParamSpec(k, quanser.UNITS[k], k) for k in
                     ("V_s0", "K_f", "J_p", "J_e", "J_lambda", "K1", "K2", "K3"))

    def _fit(self, records, upstream, options, init):
        rec = records[0]
        rec.require_samples(20, "a hover average")
        vf, vb = voltages(rec)
        e = elevation(rec, upstream)
        p = rec.signal("pitch") if rec.has("pitch") else np.zeros(rec.n)
        k = int((1 - options["tail"]) * rec.n)
        vs0_t = (vf + vb)[k:] * np.cos(p[k:]) / np.cos(e[k:])
        if np.max(np.abs(e[k:])) > math.radians(30):
            raise InputError(f"{rec.label}: the elevation is {math.degrees(np.mean(e[k:])):.1f}° "
                             "in the settled part: not a hover")
        vs0 = float(vs0_t.mean())
        vs0_se = block_mean_se(vs0_t)
        params = {"V_s0": Parameter(vs0, "V", vs0_se, self.name)}
        diags = {"settled_from_s": float(rec.signal("t")[k]) if rec.has("t") else k,
                 "mean_elev_deg": math.degrees(float(np.mean(e[k:]))),
                 "mean_pitch_deg": math.degrees(float(np.mean(p[k:])))}
        geom = geometry(rec, upstream, needed_by=self.name, required=False)
        notes = []
        if geom is not None:
            def core(v):
                kf = quanser.kf_from_hover(v, geom, geom["g"])
                vals = quanser.complete({**geom, "K_f": kf})
                gk = quanser.gains(vals)
                return np.array([kf, vals["J_p"], vals["J_e"], vals["J_lambda"], gk["K1"],
                                 gk["K2"], gk["K3"]])
            v = core(vs0)
            dv = (core(vs0 * (1 + 1e-7)) - core(vs0 * (1 - 1e-7))) / (2e-7 * vs0)
            for key, val, d in zip(("K_f", "J_p", "J_e", "J_lambda", "K1", "K2", "K3"), v, dv):
                params[key] = Parameter(float(val), quanser.UNITS[key], float(abs(d) * vs0_se),
                                        self.name)
            params.update(geometry_parameters(geom, self.name))
            notes.append("J_p, J_e, J_lambda, K1, K2, K3 follow from the point-mass model of the "
                         "geometry (both lab reports found it inaccurate: compare with "
                         "flight-dynamics)")
        else:
            notes.append("no geometry given (l_c, l_h, l_p, m_c, m_p): only V_s0 is identified")
        t = rec.signal("t") if rec.has("t") else np.arange(rec.n)
        figs = [Figure("hover", "t [s]", "Vs·cos p / cos e [V]",
                       [Series(t, (vf + vb) * np.cos(p) / np.cos(e), "instantaneous"),
                        Series([t[k], t[-1]], [vs0, vs0], "settled mean", "dashed")],
                       caption="hover voltage")]
        return ExperimentResult(self.name, params, diags, notes=notes, figures=figs)
