"""Body dynamics (CE150 manual 3.4, 3.5) → I_elev, B_elev (``--axis azim``: I_azim, B_azim).

Free damped oscillation after the body is displaced and released, at a constant command
(u1; for the azimuth the axis is inclined, u2 constant and the main motor off). Linearised
about the settled angle ψ̄:

    I·δψ'' + Bψ·δψ' + τg·cos ψ̄·δψ = 0,   ωn² = τg·cos ψ̄/I,   2ζωn = Bψ/I,

so I = τg·cos ψ̄/ωn² and Bψ = 2ζωn·I (τgext and φ̄ for the azimuth).

Methods (``--method``):

- ``peaks`` (manual 3.4.1): logarithmic decrement δ = ln(A_k/A_k+1) and period from successive
  maxima, averaged over every usable peak (those above ten times the noise), ζ = δ/√(4π² + δ²);
  standard errors from the scatter of the per-cycle values.
- ``linear``: least squares of a damped sinusoid c + A·e^(−σt)·cos(ωd·t + φ) to every sample;
  ωn² = σ² + ωd², B = 2σ·I; standard errors from that fit (delta method).
- ``nonlinear`` (default, manual 3.4.2): I, B and the initial state (ψ0, ψ'0) of
  I·ψ'' + Bψ·ψ' + τg·sin ψ = a1·u1·|u1| + b1·u1 fitted to every sample by simulation
  (CasADi grey-box, :mod:`heli_id.fitting.greybox`), started from the peaks estimate.

The linear methods assume sin ψ ≈ ψ̄ + cos ψ̄·δψ: for a release amplitude A the pendulum's
period grows by about A²/16, biasing I by about A²/8. The report compares the three methods
and says when the amplitude makes the linear ones unreliable.

Several files at different command levels (manual 3.4.3: damping grows with rotor speed):
I is common, B is fitted per level and reported as ``diagnostics.B_elev_vs_u1`` (a list of
``{u1, B_elev, stderr}``) with a weighted straight line B(u) = B0 + B1·u; the parameter
``B_elev`` is that line at the median level. Standard errors include τg's uncertainty.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import (Experiment, ExperimentResult, Figure, Option, ParamSpec,
                                      Series, Table, fit_diagnostics)
from heli_id.experiments.dynamic import (upstream_stderrs, angle, check_uniform, fit_figures, input_signal,
                                         measured_output, noise_level, settled_value)
from heli_id.fitting import linear_lsq, nonlinear_lsq
from heli_id.fitting.greybox import GreyBoxProblem, GreyBoxRecord, fit_greybox
from heli_id.io.params import Parameter
from heli_id.models import ce150

SETUP = {  # axis: (command, other command, gravity, a, b, I, B, config, state index)
    "elev": ("u1", "u2", "tau_g", "a1", "b1", "I_elev", "B_elev", ce150.AZIMUTH_FIXED, 0),
    "azim": ("u2", "u1", "tau_gext", "a2", "b2", "I_azim", "B_azim",
             ce150.ELEVATION_FIXED_INCLINED, 2),
}


def dominant_period(t, x) -> float:
    """Period [s] of the strongest spectral line of x (zero-padded FFT, mean removed)."""
    n = 1 << int(np.ceil(np.log2(8 * x.size)))
    X = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), n))
    f = np.fft.rfftfreq(n, t[1] - t[0])
    k = int(np.argmax(X[1:])) + 1
    return 1.0 / f[k]


def _peaks(t, x, noise):
    """Indices of successive maxima of the oscillation x about zero: one per period (spacing
    from the dominant spectral line), each standing out by more than ten times the noise."""
    from scipy.signal import find_peaks

    T = dominant_period(t, x)
    dist = max(1, int(0.6 * T / (t[1] - t[0])))
    idx, _ = find_peaks(x, distance=dist, prominence=5 * noise)
    idx = idx[x[idx] > 10 * noise]
    if idx.size > 1:   # successive only: stop at the first gap of more than 1.5 periods
        cut = np.flatnonzero(np.diff(t[idx]) > 1.5 * T)
        if cut.size:
            idx = idx[: cut[0] + 1]
    return idx


class BodyDynamics(Experiment):
    name = "body-dynamics"
    summary = "inertia and damping from a released free oscillation"
    table_columns = ("t",)
    options = (
        Option("axis", str, "elev", "elevation (I_elev, B_elev) or inclined azimuth "
               "(I_azim, B_azim)", choices=("elev", "azim")),
        Option("method", str, "nonlinear", "peaks (log decrement), linear (damped sinusoid) "
               "or nonlinear (CasADi simulation fit)", choices=("peaks", "linear", "nonlinear")),
        Option("shooting", str, "auto", "single or multiple shooting for the nonlinear fit "
               "(auto: single, lifted to multiple when that fails)", choices=("auto", "single", "multiple")),
    )

    def needs(self, options):
        s = SETUP[options["axis"]]
        return (s[2], s[3], s[4])

    def uses(self, options):
        a = options["axis"]
        return (f"k_{a}", f"y_{a}0")

    def gives(self, options):
        s = SETUP[options["axis"]]
        return (ParamSpec(s[5], "kg*m^2", "moment of inertia"),
                ParamSpec(s[6], "N*m*s", "viscous damping"))

    # --------------------------------------------------------------- linear
    def _peaks_method(self, t, psi, tau):
        psi_bar = settled_value(psi)
        x = psi - psi_bar
        noise = noise_level(psi)
        idx = _peaks(t, x, noise)
        if idx.size < 3:
            raise InputError(f"too short or too flat: {idx.size} usable peaks above ten times the "
                             f"noise ({noise:.2g} rad); displace the body further or log longer")
        A, tp = x[idx], t[idx]
        dec = np.log(A[:-1] / A[1:])
        per = np.diff(tp)

        def core(d, T, tau_, pb):
            zeta = d / math.sqrt(4 * math.pi ** 2 + d * d)
            wn = 2 * math.pi / T / math.sqrt(1 - zeta ** 2)
            I = tau_ * math.cos(pb) / wn ** 2
            return np.array([I, 2 * zeta * wn * I])

        d, T = float(dec.mean()), float(per.mean())
        se_d = float(dec.std(ddof=1) / math.sqrt(dec.size)) if dec.size > 1 else float("nan")
        se_T = float(per.std(ddof=1) / math.sqrt(per.size)) if per.size > 1 else float("nan")
        est = core(d, T, tau, psi_bar)
        G = np.column_stack([(core(d + h, T, tau, psi_bar) - core(d - h, T, tau, psi_bar)) / (2 * h)
                             for h in [1e-6 * max(abs(d), 1e-3)]] +
                            [(core(d, T + h, tau, psi_bar) - core(d, T - h, tau, psi_bar)) / (2 * h)
                             for h in [1e-6 * T]])
        cov = G @ np.diag([se_d ** 2, se_T ** 2]) @ G.T
        return {"I": est[0], "B": est[1], "cov": cov, "psi_bar": psi_bar, "n_peaks": int(idx.size),
                "log_decrement": d, "period_s": T, "peak_t": tp, "peak_x": A + psi_bar,
                "amplitude": float(A[0]), "zeta": d / math.sqrt(4 * math.pi ** 2 + d * d)}

    def _scan_start(self, t, psi, y, tau, vals, axis, level, rec):
        """Start for a heavily damped record with too few peaks: ωd from the dominant
        spectral line, ζ from a scan of the simulated cost."""
        from heli_id.experiments.dynamic import simulate_cost

        cmd, other, gkey, akey, bkey, Ikey, Bkey, config, si = SETUP[axis]
        psi_bar = settled_value(psi)
        amp = float(np.max(np.abs(psi - psi_bar)))
        if amp < 10 * noise_level(psi):
            raise InputError(f"{rec.label}: too flat: the release amplitude {amp:.2g} rad is "
                             "within ten times the noise; displace the body further")
        v = ce150.complete(vals)
        U = np.zeros((t.size, 2))
        U[:, 0 if cmd == "u1" else 1] = level
        x0 = np.zeros(len(ce150.STATES))
        x0[si] = psi[0]
        x0[[4, 5, 8] if cmd == "u1" else [6, 7]] = level
        if axis == "azim":
            v["K_r"] = 0.0
        best = None
        for wn in np.logspace(np.log10(0.3), np.log10(30.0), 12):
            for zeta in (0.05, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0):
                I = tau * math.cos(psi_bar) / wn ** 2
                c = simulate_cost({**v, Ikey: I, Bkey: 2 * zeta * wn * I}, t, U, x0, config, y,
                                  0 if axis == "elev" else 1)
                if best is None or c < best[0]:
                    best = (c, zeta, I, 2 * zeta * wn * I, wn)
        T = 2 * math.pi / best[4]
        if T > (t[-1] - t[0]):
            raise InputError(f"{rec.label}: too short: the record is shorter than one period of "
                             f"the oscillation (about {T:.3g} s)")
        _, zeta, I, B, _ = best
        return {"I": I, "B": B, "cov": np.full((2, 2), np.nan), "psi_bar": psi_bar, "n_peaks": 0,
                "log_decrement": float("nan"), "period_s": T, "peak_t": np.array([]),
                "peak_x": np.array([]), "amplitude": amp, "zeta": zeta, "scan": True}

    def _linear_method(self, t, psi, tau, start):
        t0 = t - t[0]
        wd0 = 2 * math.pi / start["period_s"]
        sig0 = start["zeta"] * wd0 / math.sqrt(1 - start["zeta"] ** 2)
        x0 = psi[0] - start["psi_bar"]

        def model(th):
            c, A, s, w, ph = th
            return c + A * np.exp(-s * t0) * np.cos(w * t0 + ph)
        fit = nonlinear_lsq(lambda th: psi - model(th), [start["psi_bar"], x0, sig0, wd0, 0.0],
                            ["c", "A", "sigma", "omega_d", "phase"], ["rad", "rad", "1/s", "rad/s", "rad"])
        c, A, s, w, ph = fit.values

        def core(th):
            c_, s_, w_ = th
            wn2 = s_ * s_ + w_ * w_
            I = tau * math.cos(c_) / wn2
            return np.array([I, 2 * s_ * I])
        th = np.array([c, s, w])
        G = np.column_stack([(core(th + h * e) - core(th - h * e)) / (2 * h * 1.0)
                             for e, h in zip(np.eye(3), 1e-6 * np.maximum(np.abs(th), 1e-6))])
        G = G / 1.0
        sub = fit.covariance[np.ix_([0, 2, 3], [0, 2, 3])]
        est = core(th)
        return {"I": est[0], "B": est[1], "cov": G @ sub @ G.T, "psi_bar": c, "fit": fit,
                "pred": model(fit.values)}

    # ------------------------------------------------------------------ fit
    def _fit(self, records, upstream, options, init):
        axis = options["axis"]
        cmd, other, gkey, akey, bkey, Ikey, Bkey, config, si = SETUP[axis]
        base = self.upstream_values(upstream, options)
        sets = []
        for rec in records:
            t = check_uniform(rec)
            u = input_signal(rec, cmd)
            if np.ptp(u) > 1e-9:
                raise InputError(f"{rec.label}: '{cmd}' changes during the record: body-dynamics "
                                 "needs a constant command (use --t-start/--t-end)")
            y, vals, yunit = measured_output(rec, axis, base, self.name)
            tau = vals[gkey]
            if "delta_m" in rec.meta:
                tau = tau + rec.meta_float("delta_m") * rec.meta_float("g", 9.81) * rec.meta_float("l0")
                vals[gkey] = tau
            psi = angle(y, axis, vals)
            try:
                pk = self._peaks_method(t, psi, tau)
            except InputError as e:
                if options["method"] != "nonlinear":
                    raise InputError(f"{rec.label}: {e} (the nonlinear method needs no peaks)") \
                        from None
                pk = self._scan_start(t, psi, y, tau, vals, axis, float(u[0]), rec)
            sets.append({"rec": rec, "t": t, "u": u, "y": y, "psi": psi, "vals": vals,
                         "tau": tau, "peaks": pk, "level": float(u[0]), "yunit": yunit})
        tau_se = upstream.get(gkey).stderr or 0.0
        method = options["method"]
        warns, notes = [], []
        per_level = []
        comparisons = {}
        for s in sets:
            if s["peaks"].get("scan"):
                continue
            comparisons.setdefault("peaks", []).append((s["peaks"]["I"], s["peaks"]["B"]))
            if method in ("linear", "nonlinear"):
                s["linear"] = self._linear_method(s["t"], s["psi"], s["tau"], s["peaks"])
                comparisons.setdefault("linear", []).append((s["linear"]["I"], s["linear"]["B"]))
        figs, diags = [], {}
        if method == "nonlinear":
            self._up_se = upstream_stderrs(upstream, self.needs(options) + self.uses(options))
            g = self._nonlinear(sets, axis, options, init)
            res = g.result
            if not res.success:
                raise FitError(f"body-dynamics: the nonlinear fit did not converge "
                               f"({g.solver_status}); try --method peaks or --init {Ikey}=…")
            if res.at_bound:
                raise FitError(f"body-dynamics: {', '.join(res.at_bound)} at its bound: the "
                               "record does not support the model")
            bad = [w for w in res.identifiability.warnings if Ikey in w or Bkey in w]
            if bad:
                raise FitError("body-dynamics: " + "; ".join(bad))
            ii = g.param_index
            I_val = float(res.values[ii[Ikey][0]])
            I_se_fit = float(res.stderr[ii[Ikey][0]])
            for k, s in enumerate(sets):
                j = ii[Bkey][k] if len(ii[Bkey]) > 1 else ii[Bkey][0]
                per_level.append((s["level"], float(res.values[j]), float(res.stderr[j])))
            comparisons["nonlinear"] = [(I_val, b) for _, b, _ in per_level]
            I_se = I_se_fit      # includes the upstream parameters (engine's propagation)
            f, d, w = fit_figures("oscillation", [(s["t"], s["y"], yp[:, 0], None)
                                                   for s, yp in zip(sets, g.predictions)],
                                  f"y_{axis}" if sets[0]["yunit"] == "MU" else axis,
                                  sets[0]["yunit"], [cmd], res)
            figs += f; diags.update(d); warns += w
            diags.update(fit_diagnostics(res))
            diags["shooting"] = g.shooting
            diags["iterations"] = g.iterations
        else:
            key = "peaks" if method == "peaks" else "linear"
            Is = np.array([s[key]["I"] for s in sets])
            Ivar = np.array([s[key]["cov"][0, 0] for s in sets])
            wts = 1 / np.where(Ivar > 0, Ivar, np.nan)
            if np.all(np.isfinite(wts)):
                I_val = float(np.sum(wts * Is) / np.sum(wts))
                I_se = float(math.sqrt(1 / np.sum(wts)))
            else:
                I_val, I_se = float(Is.mean()), float("nan")
            rel_tau = tau_se / sets[0]["tau"] if sets[0]["tau"] else 0.0
            I_se = math.hypot(I_se, I_val * rel_tau)
            for s in sets:
                c = s[key]["cov"]
                per_level.append((s["level"], float(s[key]["B"]),
                                  math.hypot(math.sqrt(max(c[1, 1], 0)), s[key]["B"] * rel_tau)))
            for k, s in enumerate(sets):
                ser = [Series(s["t"], s["psi"], "measured")]
                if key == "linear":
                    ser.append(Series(s["t"], s["linear"]["pred"], "damped sinusoid", "dashed"))
                ser.append(Series(s["peaks"]["peak_t"], s["peaks"]["peak_x"], "peaks used", "points"))
                figs.append(Figure(f"oscillation{k + 1}", "t [s]", f"{axis} [rad]", ser,
                                   caption=f"free oscillation at {cmd} = {s['level']:.3g} MU"))
            diags["n_obs"] = int(sum(s["t"].size for s in sets))
        # methods compared, and where the linearisation fails
        amp = max(s["peaks"]["amplitude"] for s in sets)
        diags["release_amplitude_rad"] = amp
        diags["linearisation_bias_I"] = amp ** 2 / 8
        diags["methods"] = {m: {"I": float(np.mean([a for a, _ in v])),
                                "B": [float(b) for _, b in v]} for m, v in comparisons.items()}
        if "nonlinear" in comparisons and "peaks" in comparisons:
            dI = abs(diags["methods"]["peaks"]["I"] - I_val) / I_val
            diags["peaks_vs_nonlinear_I"] = dI
            if amp ** 2 / 8 > 0.01 or dI > 0.03:
                notes.append(f"release amplitude {amp:.3g} rad: the linearised methods (peaks, "
                             f"linear) are biased by about {100 * amp ** 2 / 8:.1f} % in I "
                             f"(peaks differ from nonlinear by {100 * dI:.1f} %); the nonlinear fit "
                             "does not assume small angles")
            else:
                notes.append(f"peaks and nonlinear agree on I to {100 * dI:.2f} % (release "
                             f"amplitude {amp:.3g} rad: the linearisation holds)")
        params = {Ikey: Parameter(I_val, "kg*m^2", I_se, self.name)}
        tables = [Table("per level", [f"{cmd} [MU]", f"{Bkey} [N*m*s]", "stderr [N*m*s]",
                                      "peaks", "log decrement", "period [s]"],
                        [[u, b, se, s["peaks"]["n_peaks"], s["peaks"]["log_decrement"],
                          s["peaks"]["period_s"]] for (u, b, se), s in zip(per_level, sets)])]
        if len(per_level) == 1:
            params[Bkey] = Parameter(per_level[0][1], "N*m*s", per_level[0][2], self.name)
        else:
            U = np.array([p[0] for p in per_level]); Bv = np.array([p[1] for p in per_level])
            Bse = np.array([p[2] for p in per_level])
            diags[f"{Bkey}_vs_{cmd}"] = [{cmd: float(u), Bkey: float(b), "stderr": float(se)}
                                          for u, b, se in per_level]
            if np.unique(np.round(U, 9)).size >= 2:
                line = linear_lsq(np.column_stack([np.ones_like(U), U]), Bv, ["B0", "B1"],
                                  ["N*m*s", "N*m*s/MU"], weights=1 / Bse ** 2,
                                  sigma_known=True)   # per-level standard errors are known
                um = float(np.median(U))
                xv = np.array([1.0, um])
                Bm = float(xv @ line.values)
                Bm_se = float(math.sqrt(xv @ line.covariance @ xv))
                diags[f"{Bkey}_line"] = {"B0": float(line.values[0]), "B0_stderr": float(line.stderr[0]),
                                         "B1": float(line.values[1]), "B1_stderr": float(line.stderr[1]),
                                         "at": um}
                params[Bkey] = Parameter(Bm, "N*m*s", Bm_se, self.name)
                notes.append(f"{Bkey} grows by {line.values[1]:.3g} ± {line.stderr[1]:.2g} N·m·s per "
                             f"MU of {cmd}; {Bkey} is the line at the median level {um:.3g} MU")
                uu = np.linspace(U.min(), U.max(), 50)
                figs.append(Figure(f"{Bkey}_vs_{cmd}", f"{cmd} [MU]", f"{Bkey} [N*m*s]",
                                   [Series(U, Bv, "per level", "errorbar", yerr=Bse),
                                    Series(uu, line.values[0] + line.values[1] * uu, "weighted line")],
                                   caption="damping against the command (manual 3.4.3)"))
            else:
                params[Bkey] = Parameter(float(np.mean(Bv)), "N*m*s",
                                         float(np.sqrt(np.sum(Bse ** 2)) / Bse.size), self.name)
        diags["method"] = method
        used = {k: upstream.get(k) for k in self.needs(options) + self.uses(options) if k in upstream}
        return ExperimentResult(self.name, params, diags, warnings=warns, notes=notes,
                                figures=figs, tables=tables, upstream_used=used)

    def _nonlinear(self, sets, axis, options, init):
        cmd, other, gkey, akey, bkey, Ikey, Bkey, config, si = SETUP[axis]
        vals = ce150.complete(sets[0]["vals"])
        multi = len(sets) > 1
        vals[Ikey] = init.get(Ikey, float(np.mean([s["peaks"]["I"] for s in sets])))
        vals[Bkey] = [init.get(Bkey, s["peaks"]["B"]) for s in sets] if multi else \
            init.get(Bkey, sets[0]["peaks"]["B"])
        recs = []
        for s in sets:
            u = s["u"]
            U = np.zeros((u.size, 2))
            U[:, 0 if cmd == "u1" else 1] = u
            x0 = np.zeros(len(ce150.STATES))
            x0[si] = s["psi"][0]
            lvl = s["level"]
            if cmd == "u1":
                x0[4] = x0[5] = x0[8] = lvl
            else:
                x0[6] = x0[7] = lvl
            free = [False] * len(ce150.STATES)
            free[si] = free[si + 1] = True
            recs.append(GreyBoxRecord(s["t"], U, s["y"][:, None], x0, free, s["rec"].label))
        local = (Bkey,) if multi else ()
        if axis == "azim":
            vals["K_r"] = 0.0
        taus = [s["tau"] for s in sets]
        if len(set(np.round(taus, 15))) > 1:
            raise InputError("body-dynamics: the records carry different extra masses; fit them "
                             "separately")
        prob = GreyBoxProblem(ce150.ode(config), ce150.output(config, (0 if axis == "elev" else 1,)),
                              ce150.PARAMS, vals, [Ikey, Bkey], ce150.UNITS, recs, local=local,
                              lower={Ikey: 1e-7, Bkey: 1e-8}, state_names=ce150.STATES,
                              state_units=ce150.STATE_UNITS, upstream_se=self._up_se)
        return fit_greybox(prob, shooting=options["shooting"])
