"""Today's diagnostics dicts read into the plain values of page 1 (:mod:`heli_id.report.summary`).

One function per model kind writes the model as a textbook does (:func:`tf_model`,
:func:`ss_model`, :func:`arx_model`, :func:`greybox_model`, :func:`frf_model`; every other
experiment: :func:`rig_model`, its parameter table); :func:`fit_rows` and :func:`verdicts`
read the records and residual tests every kind shares. They read the same dicts whether
they come from a fit just run (:class:`heli_id.experiments.outcome.ExperimentResult`) or from a
parameter file's provenance (``heli-id report``), gathered in :class:`Facts`. When the
results become typed records, these functions are the one place to point at their fields.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from heli_id.report.figures import Table
from heli_id.report.summary import FitRow, ModelText, Summary, Verdict, by_output
from heli_id.report.text import complex_text, no_parameters_text, parameter_rows, rounded

SUPERSCRIPT = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


@dataclass(frozen=True, kw_only=True)
class Facts:
    """What one experiment run left: as :class:`ExperimentResult` holds it, or as a parameter
    file's provenance entry and parameters do."""

    experiment: str
    parameters: Mapping[str, Any]            # name -> Parameter (value, unit, stderr)
    matrices: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    diagnostics: Mapping[str, Any] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)
    warnings: Sequence[str] = ()
    notes: Sequence[str] = ()
    inputs: Sequence[Mapping[str, Any]] = ()     # provenance inputs: path, sha256, role


def names(v) -> list[str]:
    """An option naming signals (``"a,b"``, a list, or one name) as a list."""
    if v is None:
        return []
    if isinstance(v, (list, tuple)):
        return [str(x) for x in v]
    return [s.strip() for s in str(v).split(",") if s.strip()]


def outputs_of(f: Facts) -> list[str]:
    fp = f.diagnostics.get("fit_percent")
    if isinstance(fp, Mapping):
        return [str(k) for k in fp]
    per = f.diagnostics.get("outputs")
    return names(f.options.get("output")) or (list(per) if isinstance(per, Mapping) else [])


# ------------------------------------------------------------------ the models
def _coef(p) -> str:
    if p is None:
        return "?"
    finite = p.stderr is not None and math.isfinite(p.stderr) and p.stderr > 0
    return f"({rounded(p.value, p.stderr)})" if finite else rounded(p.value, None)


def _power(k: int) -> str:
    return "" if k == 0 else "s" if k == 1 else "s" + str(k).translate(SUPERSCRIPT)


def polynomial(terms: Sequence[tuple[str, int]]) -> str:
    """``(0.054 ± 0.031) s + (0.0362 ± 0.0046)``: coefficient texts and their powers of s."""
    parts = [(c + " " + _power(k)).strip() if c != "1" else (_power(k) or "1") for c, k in terms]
    return " + ".join(parts)


def fraction(name: str, num: str, den: str, tail: str = "") -> list[str]:
    """A fraction in three monospace lines: ``name = num / den`` with a bar, ``tail`` after."""
    w = max(len(num), len(den))
    pad = " " * (len(name) + 3)
    return [pad + num.center(w).rstrip(), f"{name} = " + "─" * w + tail,
            pad + den.center(w).rstrip()]


def pole_table(title: str, roots, stderr=None) -> Table:
    """Poles (or zeros) of a continuous-time model: the root, natural frequency, damping
    ratio and time constant (a real root)."""
    rows = []
    for i, (re, im) in enumerate(roots):
        wn = math.hypot(re, im)
        se = "" if not stderr else f"re ± {stderr[i][0]:.2g}, im ± {stderr[i][1]:.2g}"
        zeta = -re / wn if wn > 0 else float("nan")
        tau = f"{-1 / re:.4g}" if im == 0 and re < 0 else ""
        rows.append([complex_text(re, im), se, f"{wn:.4g}", f"{zeta:.3g}" if wn else "", tau])
    cols = ["root [1/s]", "std. error", "ωn [rad/s]", "ζ [1]", "τ [s]"]
    if not stderr:
        cols, rows = cols[:1] + cols[2:], [r[:1] + r[2:] for r in rows]
    return Table(title, cols, rows)


def _per_output(v, out: str, many: bool):
    if many and isinstance(v, Mapping):
        return v.get(out)
    return v


def tf_model(f: Facts) -> ModelText:
    """``y(s)/u(s) = (b₀ s^M + … + b_M) / (s^N + a₁ s^(N−1) + … + a_N) · e^(−τ s)``, each
    coefficient ± its standard error, then the poles and zeros."""
    outs, inp = outputs_of(f) or ["y"], (names(f.options.get("input")) or ["u1"])[0]
    many, d = len(outs) > 1, f.diagnostics
    lines, tables = [], []
    for out in outs:
        pre = f"{out}_" if many else ""
        num = sorted(k for k in f.parameters if k.startswith(pre + "num_"))
        den = sorted(k for k in f.parameters if k.startswith(pre + "den_"))
        M, N = len(num) - 1, len(den)
        numt = polynomial([(_coef(f.parameters[k]), M - i) for i, k in enumerate(num)])
        dent = polynomial([("1", N)] + [(_coef(f.parameters[k]), N - 1 - i)
                                        for i, k in enumerate(den)])
        delay = f.parameters.get(pre + "delay")
        tau = delay.value if delay is not None else float(_per_output(d.get("delay_s"), out,
                                                                      many) or 0.0)
        tail = ""
        if tau:
            tail = f" · e^(−{_coef(delay) if delay is not None else f'{tau:.4g}'} s)"
        x0 = _per_output(d.get("x0"), out, many) or f.options.get("x0")
        lines += fraction(f"{out}(s)/{inp}(s)", numt, dent, tail)
        lines += [f"(coefficients in descending powers of s, ± one standard error; initial "
                  f"state: {x0}" + (f"; delay {tau:.4g} s" if tau else "; no delay") + ")", ""]
        poles = _per_output(d.get("poles_continuous"), out, many) or []
        zeros = _per_output(d.get("zeros_continuous"), out, many) or []
        if poles:
            tables.append(pole_table(f"poles of {out}/{inp}", poles))
        if zeros:
            tables.append(pole_table(f"zeros of {out}/{inp}", zeros))
    return ModelText(heading="Transfer function", lines=lines[:-1] if lines else [],
                     parameters=parameter_rows(f.parameters), tables=tables)


def gain_table(gains: Mapping[str, Any]) -> Table:
    """Static gains ``{"y/u": {value, stderr, unit}}`` (or plain numbers) as a table."""
    rows = []
    for k, g in gains.items():
        if isinstance(g, Mapping):
            rows.append([k, rounded(float(g["value"]), g.get("stderr")), g.get("unit") or ""])
        elif isinstance(g, (int, float)):
            rows.append([k, rounded(float(g), None), ""])
    return Table("static gains", ["output/input", "gain ± std. error", "unit"], rows)


def ss_model(f: Facts) -> ModelText:
    """A state-space model: its order and time, the poles with their errors, static gains."""
    d = f.diagnostics
    time = d.get("time", "continuous")
    eq = ("dx/dt = A x + B u,  y = C x + D u" if time == "continuous"
          else "x(k+1) = A x(k) + B u(k),  y(k) = C x(k) + D u(k)")
    lines = [f"{eq}   (order {d.get('order', '?')}, {time} time, {d.get('criterion', 'oe')} "
             f"criterion, {d.get('structure', '')} structure; A, B, C, D in the parameter file "
             "and the appendix)".replace(",  structure", "")]
    tables = []
    if d.get("poles_continuous"):
        tables.append(pole_table("poles", d["poles_continuous"], d.get("poles_stderr")))
    if isinstance(d.get("static_gain"), Mapping):
        tables.append(gain_table(d["static_gain"]))
    delays = d.get("delays_s")
    if isinstance(delays, Mapping) and any(delays.values()):
        lines.append("input delays: " + ", ".join(f"{k} {v:.4g} s" for k, v in delays.items()))
    return ModelText(heading="State-space model", lines=lines,
                     parameters=parameter_rows(f.parameters), tables=tables)


def arx_model(f: Facts) -> ModelText:
    """ARX: A(q) y = B(q) u per output, its orders, sample time, poles and static gains."""
    d, lines, tables = f.diagnostics, [], []
    for out, o in (d.get("outputs") or {}).items():
        if not isinstance(o, Mapping):
            continue
        lines.append(f"{out}: A(q) {out}(k) = Σ B_i(q) u_i(k − nk) + e(k), na = {o.get('na')}, "
                     f"nb = {o.get('nb')}, nk = {o.get('nk')}, Ts = {d.get('Ts', 0):.4g} s")
        if o.get("poles_continuous"):
            tables.append(pole_table(f"poles of {out} (continuous equivalents)",
                                     o["poles_continuous"]))
        if isinstance(o.get("static_gain"), Mapping):
            tables.append(gain_table({f"{out}/{u}": g for u, g in o["static_gain"].items()}))
    return ModelText(heading="ARX model", lines=lines, parameters=parameter_rows(f.parameters),
                     tables=tables)


def greybox_model(f: Facts) -> ModelText:
    """A grey-box model: which model file, its states, and its parameters with units."""
    d = f.diagnostics
    m = d.get("model") if isinstance(d.get("model"), Mapping) else {}
    which = m.get("name") or os.path.basename(str(m.get("path") or f.options.get("model", "")))
    states = (d.get("initial_states") or [{}])[0]
    lines = [f"model {which} (sha256 {str(m.get('sha256', ''))[:12]}…): dx/dt = f(x, u, p), "
             f"y = h(x, u, p)" + (f"; states {', '.join(states)}" if states else ""),
             f"outputs {', '.join(outputs_of(f))}; initial state {d.get('x0', '')}; "
             f"{d.get('shooting', '')} shooting"]
    return ModelText(heading="Grey-box model", lines=lines, parameters=parameter_rows(f.parameters))


def frf_model(f: Facts) -> ModelText:
    d = f.diagnostics
    return ModelText(heading="Frequency response", lines=[
        f"{d.get('output', 'y')}/{d.get('input', 'u')}: method {d.get('method', '')}, "
        f"resolution {d.get('resolution_hz', float('nan')):.4g} Hz, sample time "
        f"{d.get('Ts', float('nan')):.4g} s (the response itself: the figures and the CSV)"])


def rig_model(f: Facts) -> ModelText:
    """A rig experiment: its parameter table, as every report has shown it."""
    return ModelText(heading="Parameters",
                     parameters=parameter_rows(f.parameters) or [no_parameters_text(f)])


MODELS: dict[str, Callable[[Facts], ModelText]] = {
    "tf": tf_model, "ss": ss_model, "arx": arx_model, "greybox": greybox_model,
    "frf": frf_model}


# ------------------------------------------------------------------ records and tests
def _estimation_rmse(f: Facts, outs: Sequence[str]) -> tuple[dict, dict]:
    d, per = f.diagnostics, f.diagnostics.get("outputs")
    rm, un = {}, dict(d.get("rmse_unit") or {}) if isinstance(d.get("rmse_unit"), Mapping) else {}
    if isinstance(d.get("rmse_outputs"), Mapping):
        rm = {str(k): float(v) for k, v in d["rmse_outputs"].items()}
    elif isinstance(per, Mapping):
        rm = {o: float(per[o]["rmse"]) for o in outs if isinstance(per.get(o), Mapping)
              and isinstance(per[o].get("rmse"), (int, float))}
    x0 = f.matrices.get(f"{outs[0]}_x0" if len(outs) > 1 else "x0") if outs else None
    if f.experiment == "tf" and x0 and not un:
        for o in outs:
            m = f.matrices.get(f"{o}_x0" if len(outs) > 1 else "x0") or {}
            un[o] = m.get("unit", "")
    if len(outs) == 1 and "" not in rm and outs[0] in rm:
        rm[""], un[""] = rm[outs[0]], un.get(outs[0], "")
    return rm, un


def fit_rows(f: Facts) -> list[FitRow]:
    """The estimation record(s) and every validation record, in order."""
    d, outs = f.diagnostics, outputs_of(f)
    if "fit_percent" not in d and "validation" not in d:
        return []
    files = [i["path"] for i in f.inputs if not i.get("role")]
    rm, un = _estimation_rmse(f, outs)
    window = None
    if f.options.get("t_start") is not None or f.options.get("t_end") is not None:
        window = (f.options.get("t_start"), f.options.get("t_end"))
    x0 = str(d.get("x0") or f.options.get("x0") or "—")
    kind = _of(d.get("fit_percent_kind"))
    rows = []
    fp = by_output(d.get("fit_percent"))
    recs = d.get("fit_percent_records")
    if isinstance(recs, list):                      # one output: a list per record
        recs = {next(iter(fp), ""): recs}
    per_record = isinstance(recs, Mapping) and all(
        isinstance(v, list) and len(v) == len(files) for v in recs.values()) and len(files) > 1
    used = d.get("estimation_windows_s")          # the times each record's fit used
    used = [tuple(w) for w in used] if isinstance(used, list) and len(used) == max(
        1, len(files)) else None
    if fp:
        if per_record:
            for i, path in enumerate(files):
                rows.append(FitRow(record=path, role="estimation",
                                   window=used[i] if used else window, x0_rule=x0,
                                   fit_percent={k: float(v[i]) for k, v in recs.items()},
                                   kind=kind))
        else:
            one = used[0] if used and len(used) == 1 else window
            rows.append(FitRow(record=", ".join(os.path.basename(p) for p in files) or "—",
                               role="estimation", window=one, x0_rule=x0, fit_percent=fp,
                               rmse=rm, rmse_unit=un, kind=kind))
    for v in d.get("validation") or []:
        fp, rmse = by_output(v.get("fit_percent")), by_output(v.get("rmse"))
        units = dict(v.get("rmse_unit") or {})
        if "" in rmse:
            units[""] = next(iter(units.values()), "")
        rows.append(FitRow(record=str(v["file"]), role="validation",
                           window=tuple(v["window"]), x0_rule=str(v.get("x0", "")),
                           fit_percent=fp, rmse=rmse, rmse_unit=units,
                           carry_over_warning=_carry_over_said(str(v["file"]), fp, f.warnings),
                           kind=_of(v.get("fit_percent_kind"))))
    return rows


def _of(kind) -> str:
    """What a fit % is of, without where ("simulation on the estimation record" is a
    simulation, as a validation record's is)."""
    return str(kind or "simulation").split(" on the ")[0] or "simulation"


def _carry_over_said(file: str, fp: Mapping[str, float], warnings) -> dict[str, bool]:
    """Per output of a validation record, whether the carry-over warning names it
    (:func:`heli_id.solvers.validation_records.carry_over_warnings` lists the outputs as
    "NAME F % against E %"; a one-output model's as "F % against")."""
    head = f"the model does not carry over to {file}: "
    said = [w[len(head):] for w in warnings if w.startswith(head)]
    return {o: any(re.search(rf"(^|, ){re.escape(o + ' ') if o else ''}-?[\d.]+ % against", w)
                   for w in said) for o in fp}


def _tests(f: Facts) -> dict[str, dict[str, Any]]:
    """Per output: whiteness p, the input-residual p (by input), the correlation length
    [samples] and the sample time [s], as far as the diagnostics hold them."""
    d, outs = f.diagnostics, outputs_of(f) or [""]
    per = d.get("outputs") if isinstance(d.get("outputs"), Mapping) else {}
    rt = d.get("residual_tests") if isinstance(d.get("residual_tests"), Mapping) else {}
    inp = names(f.options.get("input"))
    out = {}
    for o in outs:
        src = {**d, **(per.get(o) or {})} if len(outs) == 1 or o in per else {}
        t = rt.get(o) or {}
        white = t.get("whiteness_p", src.get("residual_whiteness_p", src.get("whiteness_p")))
        cross = t.get("input_residual_p", src.get("input_residual_p"))
        if isinstance(cross, (int, float)):
            cross = {inp[0] if len(inp) == 1 else "the input": cross}
        out[o] = {"white": white, "cross": cross or {},
                  "ell": t.get("correlation_length_samples",
                               src.get("residual_correlation_length_samples",
                                       d.get("residual_correlation_length_samples"))),
                  "T": src.get("sample_time_s", d.get("sample_time_s", d.get("Ts"))),
                  "hac": "Newey-West" in str(src.get("stderr_kind", d.get("stderr_kind", ""))),
                  "white_flag": (d.get("residuals_white") or {}).get(o)
                  if isinstance(d.get("residuals_white"), Mapping) else None}
    return out


def _p(p: float) -> str:
    return "p < 0.001" if p < 1e-3 else f"p = {p:.2g}"


def verdicts(f: Facts) -> list[Verdict]:
    """The residual tests in words, with what they mean for the published errors (said
    once: an output whose verdict repeats another's says "as above")."""
    out = [_once(v, said) for said in [set()] for v in _verdicts(f)]
    return out


def _once(v: Verdict, said: set) -> Verdict:
    head, _, why = v.text.partition(": ")
    if why in said:
        return Verdict(subject=v.subject, test=v.test, passed=v.passed, text=head + " (as above)")
    said.add(why)
    return v


def _verdicts(f: Facts) -> list[Verdict]:
    out = []
    for o, t in _tests(f).items():
        white = t["white"]
        if isinstance(white, (int, float)) or t["white_flag"] is not None:
            ok = white > 0.01 if isinstance(white, (int, float)) else bool(t["white_flag"])
            said = f" ({_p(white)})" if isinstance(white, (int, float)) else ""
            ell = ""
            if t["ell"]:
                ell = f"; correlation length {t['ell']} samples" + (
                    f" = {t['ell'] * t['T']:.3g} s" if t["T"] else "")
            if ok:
                text = (f"residuals white{said}: the model leaves no structure in them; the "
                        "standard errors are the usual s²·(JᵀJ)⁻¹ ones")
            else:
                text = (f"residuals not white{said}{ell}: something in the output is not in the "
                        "model (structure, disturbance, delay); " +
                        ("the published standard errors are Newey-West ones over that length "
                         "(the white-noise ones, too small here, are in the appendix)"
                         if t["hac"] else "the published errors assume white residuals and "
                         "are too small"))
            out.append(Verdict(subject=o, test="whiteness", passed=ok, text=text))
        for u, p in t["cross"].items():
            if not isinstance(p, (int, float)):
                continue
            ok = p > 0.01
            text = (f"residuals independent of {u} ({_p(p)}): the model captures the input's "
                    "effect" if ok else
                    f"residuals correlated with {u} ({_p(p)}): part of the input's effect is "
                    "missing (a delay, a zero or a pole): the estimates may be biased, which no "
                    "standard error covers")
            out.append(Verdict(subject=o, test=f"independence of {u}", passed=ok, text=text))
    return out


# warnings that restate a residual test, said as a verdict on page 1 (the terminal keeps them)
RESTATED = ("residuals are far from white (p = ", "residuals correlate with the input beyond")


def facts_summary(f: Facts) -> Summary:
    """Page 1 of any experiment's report, from its facts."""
    model = MODELS.get(f.experiment, rig_model)(f)
    said = verdicts(f)
    warns = [w for w in f.warnings if not (said and any(r in w for r in RESTATED))]
    return Summary(model=model, fits=fit_rows(f), verdicts=said, warnings=warns,
                   notes=list(f.notes))
