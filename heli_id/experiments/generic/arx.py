"""ARX identification (CE150 manual 3.11) → ARX polynomials, poles, validation.

    y(k) + a1·y(k−1) + … + a_na·y(k−na) = b1·u(k−nk) + … + b_nb·u(k−nk−nb+1) + e(k)

per output (``--output``, repeatable: MIMO as one MISO model per output), with one or more
inputs (``--input``). The operating point is removed first (``--detrend``: the mean of a
settled prefix of ``--prefix`` s, the record mean, the metadata ``<signal>_setpoint`` values,
or none); ``--decimate q`` resamples with a zero-phase anti-alias filter (CE150 logs at
100 Hz oversample its dynamics, which biases an equation-error model towards z = 1).

Orders: ``--na``, ``--nb``, ``--nk`` take N or a range A:B; over ranges every combination is
fitted and the table of loss, AIC and FPE reported; the order with the lowest AIC is chosen
(and said, with what FPE says), among the orders whose A(z) is stable. Validation (``--validate FILE`` or ``--holdout F``, the last
fraction F of the record): fit % of the simulation and of the one-step prediction, each
labelled; residual whiteness and input-residual cross-correlation tests with 99 % bands.

Poles: discrete (roots of A) and continuous s = ln(z)/Ts (``diagnostics.poles_continuous``).
Given body-dynamics parameters (I_elev, B_elev, tau_g; the calibration for raw outputs) the
physical pendulum's poles, I·s² + B·s + τg·cos ψ̄ = 0 at the record's mean angle ψ̄, go on the
same pole map and the distance of the nearest ARX poles is reported (the manual's check).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option
from heli_id.fitting.arx import fit_arx, order_table, parse_range
from heli_id.fitting.residuals import fit_percent, residual_report
from heli_id.io.params import Parameter
from heli_id.report.figures import Figure, Series, Table


class Prepared(NamedTuple):
    U: np.ndarray            # inputs minus their operating point (decimated)
    Y: np.ndarray            # outputs minus theirs
    Ts: float                # sample time after decimation [s]
    u0: np.ndarray           # operating point of the inputs
    y0: np.ndarray           # and of the outputs
    ymean: np.ndarray        # mean of the raw outputs


def operating_point(rec, t, U, Y, inputs, outputs, options):
    mode = options["detrend"]
    if mode == "prefix":
        k = max(2, int(np.searchsorted(t, t[0] + options["prefix"])))
        if k >= t.size // 2:
            raise InputError(f"{rec.label}: --prefix {options['prefix']} s is half the record "
                             "or more")
        return U[:k].mean(axis=0), Y[:k].mean(axis=0)
    if mode == "mean":
        return U.mean(axis=0), Y.mean(axis=0)
    if mode == "setpoint":
        return (np.array([rec.meta_float(f"{u}_setpoint", hint="operating point") for u in inputs]),
                np.array([rec.meta_float(f"{y}_setpoint", Y[:, j].mean())
                          for j, y in enumerate(outputs)]))
    return np.zeros(U.shape[1]), np.zeros(Y.shape[1])


def prepare(rec, inputs, outputs, options) -> Prepared:
    t = rec.uniform_time(20, "an ARX fit")
    U = np.column_stack([rec.signal(u) for u in inputs])
    Y = np.column_stack([rec.signal(y) for y in outputs])
    u0, y0 = operating_point(rec, t, U, Y, inputs, outputs, options)
    Ud, Yd = U - u0, Y - y0
    q = options["decimate"]
    dt = float(t[1] - t[0])
    if q > 1:
        from scipy.signal import decimate

        if t.size // q < 20:
            raise InputError(f"{rec.label}: --decimate {q} leaves too few samples")
        Ud = np.column_stack([decimate(c, q, ftype="fir", zero_phase=True) for c in Ud.T])
        Yd = np.column_stack([decimate(c, q, ftype="fir", zero_phase=True) for c in Yd.T])
        dt *= q
    return Prepared(Ud, Yd, dt, u0, y0, Y.mean(axis=0))


def choose_order(rows, out: str) -> tuple[dict, list[str]]:
    """The lowest-AIC order among those with a stable A(z), and what was said about it."""
    if not rows:
        raise FitError(f"arx: no order in the ranges could be fitted to {out}")
    stable = [r for r in rows if r["stable"]] or rows
    best = min(stable, key=lambda r: r["aic"])
    fpe_best = min(stable, key=lambda r: r["fpe"])
    lowest = min(rows, key=lambda r: r["aic"])
    notes = []
    if lowest is not best:
        notes.append(f"{out}: the lowest-AIC order (na={lowest['na']}, nb={lowest['nb']}, "
                     f"nk={lowest['nk']}) has an unstable A(z) and was passed over")
    if len(rows) > 1:
        notes.append(f"{out}: order na={best['na']}, nb={best['nb']}, nk={best['nk']} chosen by "
                     f"the lowest AIC ({best['aic']:.1f}); FPE " + (
                         "agrees" if fpe_best is best else
                         f"prefers na={fpe_best['na']}, nb={fpe_best['nb']}, nk={fpe_best['nk']}"))
    return best, notes


def pendulum_poles(upstream, out, ymean):
    """The body-dynamics pendulum's poles I·s² + B·s + τg·cos ψ̄ = 0 at the mean angle."""
    if out not in ("y_elev", "elev") or not all(k in upstream for k in ("I_elev", "B_elev",
                                                                          "tau_g")):
        return None
    if out == "y_elev":
        if not all(k in upstream for k in ("k_elev", "y_elev0")):
            return None
        psi = (ymean - upstream.value("y_elev0")) / upstream.value("k_elev")
    else:
        psi = ymean
    I, B, tg = (upstream.value(k) for k in ("I_elev", "B_elev", "tau_g"))
    return np.roots([I, B, tg * math.cos(psi)]).astype(complex)


def output_figures(out, inputs, rows, tv, yv, ysim, ypred, fsim, fpred, rr, sp, phys, vlabel):
    figs = [Figure(f"validation_{out}", "t [s]", f"{out} − operating point [MU]",
                   [Series(tv, yv, "measured"),
                    Series(tv, ysim, f"simulation ({fsim:.1f} %)", "dashed"),
                    Series(tv, ypred, f"one-step prediction ({fpred:.1f} %)", "dashed")],
                   caption=f"{out} on the {vlabel}")]
    if len(rows) > 1:
        by_na = {}
        for r in rows:
            by_na.setdefault(r["na"], []).append(r["aic"])
        figs.append(Figure(f"order_{out}", "na [1]", "AIC (best over nb, nk) [1]",
                           [Series(sorted(by_na), [min(by_na[k]) for k in sorted(by_na)],
                                   "AIC", "line")], caption=f"order selection for {out}"))
    ac, cc = rr["autocorrelation"], rr["cross_correlation"]
    figs.append(Figure(f"whiteness_{out}", "lag [samples]", "residual autocorrelation [1]",
                       [Series(ac["lags"], ac["rho"], "ρ(k)")], band=ac["band99"],
                       kind="stem", caption=f"{out}: one-step residuals, 99 % band"))
    figs.append(Figure(f"crosscorr_{out}", "lag [samples]", f"correlation with {inputs[0]} [1]",
                       [Series(cc["lags"], cc["r"], "r(k)")], band=cc["band99"],
                       kind="stem", caption=f"{out}: input-residual cross-correlation"))
    series = [Series(sp.real, sp.imag, "ARX poles (s = ln z / Ts)", "points")]
    if phys is not None:
        series.append(Series(phys.real, phys.imag, "body-dynamics pendulum", "points"))
    figs.append(Figure(f"poles_{out}", "Re s [1/s]", "Im s [rad/s]", series,
                       caption=f"{out}: continuous-time poles"))
    return figs


def order_rows_table(out, rows) -> Table:
    return Table(f"order selection for {out} (estimation data)",
                 ["na", "nb", "nk", "parameters", "loss", "AIC", "FPE", "stable"],
                 [[r["na"], r["nb"], r["nk"], r["d"], r["loss"], r["aic"], r["fpe"],
                   "yes" if r["stable"] else "no"] for r in rows])


class Arx(Experiment):
    name = "arx"
    table_columns = ("t",)
    options = (
        Option("input", str, "u1", "input signal(s), comma separated (repeat --input on the "
               "command line)"),
        Option("output", str, "y_elev", "output signal(s), comma separated"),
        Option("na", str, "2:4", "order of A: N or a range A:B"),
        Option("nb", str, "1:3", "order of each B: N or a range A:B"),
        Option("nk", str, "1", "input delay in samples: N or a range A:B"),
        Option("detrend", str, "prefix", "remove the operating point: mean of a settled prefix, "
               "the record mean, metadata <signal>_setpoint, or none",
               choices=("prefix", "mean", "setpoint", "none")),
        Option("prefix", float, 2.0, "length of the settled prefix for --detrend prefix [s]"),
        Option("decimate", int, 1, "keep every q-th sample after anti-alias filtering"),
        Option("validate", str, None, "validation record (CSV/HDF5 file)", path=True),
        Option("holdout", float, 0.3, "fraction at the end held out for validation when no "
               "--validate file is given"),
    )

    def uses(self, options):
        return ("I_elev", "B_elev", "tau_g", "k_elev", "y_elev0")

    def gives(self, options):
        return ()

    def _split(self, rec, prep: Prepared, inputs, outputs, options):
        """(estimation U, Y; validation U, Y; what the validation data are)."""
        if options["validate"]:
            if len(options["validate"]) != 1:
                raise InputError(f"arx: the validation file holds {len(options['validate'])} runs "
                                 f"({', '.join(r.run or r.label for r in options['validate'])}): "
                                 "pick one with --run")
            vrec = options["validate"][0]
            v = prepare(vrec, inputs, outputs, options)
            if abs(v.Ts - prep.Ts) > 1e-9 * prep.Ts:
                raise InputError(f"{vrec.label}: sample time {v.Ts:g} s differs from the "
                                 f"estimation record's {prep.Ts:g} s")
            return prep.U, prep.Y, v.U, v.Y, f"validation file {vrec.label}"
        h = options["holdout"]
        if not 0 < h < 0.9:
            raise InputError(f"arx: --holdout {h} must be between 0 and 0.9")
        cut = int(round((1 - h) * prep.U.shape[0]))
        return (prep.U[:cut], prep.Y[:cut], prep.U[cut:], prep.Y[cut:],
                f"held-out last {100 * h:.0f} % of the record")

    def _fit(self, records, upstream, options, init):
        inputs = [s.strip() for s in options["input"].split(",") if s.strip()]
        outputs = [s.strip() for s in options["output"].split(",") if s.strip()]
        if not inputs or not outputs:
            raise InputError("arx: give at least one --input and one --output")
        if len(records) != 1:
            raise InputError(f"arx: give one estimation record (got {len(records)}); use "
                             "--validate for a second one")
        prep = prepare(records[0], inputs, outputs, options)
        Ue, Ye, Uv, Yv, vlabel = self._split(records[0], prep, inputs, outputs, options)
        ranges = [parse_range(options[k], k) for k in ("na", "nb", "nk")]
        res = ExperimentResult(self.name, {}, {
            "Ts": prep.Ts, "validation": vlabel,
            "operating_point": {**{u: float(v) for u, v in zip(inputs, prep.u0)},
                                **{y: float(v) for y, v in zip(outputs, prep.y0)}}})
        per_output = {}
        for j, out in enumerate(outputs):
            per_output[out] = self._one_output(res, out, inputs, Ue, Ye[:, j], Uv, Yv[:, j],
                                               ranges, prep, upstream, vlabel, j)
        first = per_output[outputs[0]]
        res.diagnostics.update({"outputs": per_output,
                                "fit_percent": first["fit_percent_simulation"],
                                "fit_percent_kind": "simulation on the validation data",
                                "poles_continuous": first["poles_continuous"]})
        for k in ("pole_distance_relative", "pendulum_poles"):
            if k in first:
                res.diagnostics[k] = first[k]
        res.upstream_used.update(self.upstream_used(upstream, options))
        return res

    def _one_output(self, res, out, inputs, Ue, ye, Uv, yv, ranges, prep, upstream, vlabel, j):
        """Order selection, the fit, validation, poles: numbers into ``res``, then figures."""
        rows = order_table(ye, Ue, *ranges, inputs)
        best, notes = choose_order(rows, out)
        res.notes.extend(notes)
        na, nb, nk = best["na"], best["nb"], best["nk"]
        m = fit_arx(ye, Ue, out, inputs, na, [nb] * len(inputs), [nk] * len(inputs), prep.Ts)
        if not m.fit.identifiability.identifiable:
            res.warnings.extend(f"{out}: {w}" for w in m.fit.identifiability.warnings)
        for n, v, s in zip(m.names, m.theta, m.fit.stderr):
            res.parameters[n] = Parameter(float(v), "1", float(s), self.name)
        res.matrices[f"arx_A_{out}"] = {"value": m.A.tolist(), "unit": "1"}
        for k, u in enumerate(inputs):
            res.matrices[f"arx_B_{out}_{u}"] = {"value": m.B(k).tolist(), "unit": "MU/MU"}
        ysim, ypred = m.simulate(yv, Uv), m.predict(yv, Uv)
        fsim, fpred = fit_percent(yv, ysim), fit_percent(yv, ypred)
        rr = residual_report((yv - ypred)[na:], Uv[na:, 0])
        res.warnings.extend(f"{out}: {w}" for w in rr["warnings"])
        zp, sp = m.poles(), m.poles_continuous()
        d = {"na": na, "nb": nb, "nk": nk, "fit_percent_simulation": fsim,
             "fit_percent_prediction": fpred,
             "poles_discrete": [[float(z.real), float(z.imag)] for z in zp],
             "poles_continuous": [[float(s.real), float(s.imag)] for s in sp],
             "whiteness_p": rr["autocorrelation"]["p_value"],
             "input_residual_p": rr["cross_correlation"]["p_value"],
             "residuals_white": rr["autocorrelation"]["white"]}
        phys = pendulum_poles(upstream, out, prep.ymean[j])
        if phys is not None:
            dist = [float(np.min(np.abs(sp - p))) for p in phys]
            rel = [dd / abs(p) for dd, p in zip(dist, phys)]
            d.update({"pendulum_poles": [[float(p.real), float(p.imag)] for p in phys],
                      "pole_distance": dist, "pole_distance_relative": rel})
            res.notes.append(f"{out}: the ARX poles nearest the body-dynamics pendulum lie "
                             f"{100 * max(rel):.1f} % of |s| away")
        res.tables.append(order_rows_table(out, rows))
        res.figures.extend(output_figures(out, inputs, rows, np.arange(yv.size) * prep.Ts, yv,
                                          ysim, ypred, fsim, fpred, rr, sp, phys, vlabel))
        return d
