"""Frequency response of one input-output pair with standard errors (``heli-id fit frf``).

``--method auto`` (default): **periodic** averaging when the record is periodic — its
metadata ``period`` [s] (``excite multisine`` writes it), or a period detected in the input
(it repeats to 1e-9 of its range, at least three times) — else **spa** (Blackman–Tukey, as
MATLAB ``spa``). ``periodic`` drops the first period (its transient) and takes the noise
variance from the spread of the others; ``spa`` and ``etfe`` (Welch) give the coherence and
state their resolution, and a resonance sharper than the resolution is said to be flattened
by leakage (a bias the standard errors do not contain). Formulas:
:mod:`heli_id.kinds.frf.estimator`. ``stderr`` is the standard deviation of the complex estimate.

Output: ``-o FRF.csv`` (``# input:``, ``# output:``, ``# method:`` … metadata; columns
``freq [Hz], re, im, magnitude [dB], phase [deg], stderr, coherence``), a PDF report (Bode
with the ± 3 stderr band, coherence), no parameter file; ``--json`` prints
``{"frf": {"freq_hz", "re", "im", "stderr", "coherence"}, "diagnostics": {…}}``.
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import FitError, InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, names
from heli_id.kinds.validating import check_signals
from heli_id.report.figures import bode_figures

COLUMNS = ("freq [Hz]", "re", "im", "magnitude [dB]", "phase [deg]", "stderr", "coherence")


def signal(options, key: str) -> str:
    """The one ``--input`` (``--output``) of a frequency response: a SISO estimate, so
    ``--input a --input b`` (or ``a,b``) is refused, not cut to its last name."""
    given = names(options[key])
    if len(given) != 1:
        raise InputError(f"frf: --{key} {','.join(given)}: one {key} per estimate (a frequency "
                         "response is of one output to one input; fit ss takes several)")
    return given[0]


class FrequencyResponse(Experiment):
    name = "frf"
    rig_kind = None
    summary = "frequency response with standard errors: periodic averaging, spa, etfe"
    no_start = "a frequency response is estimated, not iterated"
    listing = 207                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "frf": ("heli-id fit frf {C}arx_prbs.csv --input u1 --output y_elev -o frf.csv", ()),
    }
    table_columns = ("t",)
    csv_output = True            # -o writes the FRF table (CSV), not a parameter file
    options = (
        Option("input", str, "u1", "input signal (a column of the log; one)", repeatable=True),
        Option("output", str, "y_elev", "output signal (a column of the log; one)",
               repeatable=True),
        Option("method", str, "auto", "periodic averaging, Welch (etfe), Blackman-Tukey (spa), "
               "or auto (periodic when the record is, else spa)",
               choices=("auto", "periodic", "etfe", "spa")),
        Option("period", float, None, "period of a periodic excitation [s] (default: the "
               "metadata 'period', or detected)"),
        Option("lags", int, None, "spa: lag window length M [samples] (default N/10)"),
        Option("segment", int, None, "etfe: segment length [samples] (default N/8)"),
    )

    def gives(self, options):
        return ()

    def check_record(self, record, options):
        check_signals(self.name, options)
        missing = [n for n in (signal(options, "input"), signal(options, "output"))
                   if not record.has(n)]
        if missing:
            raise record.missing(missing)

    def _period(self, rec, u, Ts, options) -> int | None:
        from heli_id.kinds.frf.estimator import detect_period

        p = options.get("period")
        if p is None and rec.has_meta("period"):
            p = rec.meta_float("period")
        if p is None:
            return detect_period(u)
        P = p / Ts
        if p <= 0 or abs(P - round(P)) > 1e-6 * P:
            raise InputError(f"{rec.label}: period {p:g} s is not a whole number of samples "
                             f"of {Ts:g} s")
        return int(round(P))

    def _fit(self, records, upstream, options, init):
        from heli_id.kinds.frf import estimator as frf

        rec = self.one_record(records)
        t = rec.uniform_time(64, "a frequency response", any_rate=True)
        inp, out = signal(options, "input"), signal(options, "output")
        u, y = rec.signal(inp), rec.signal(out)
        if np.ptp(u) == 0:
            raise InputError(f"{rec.label}: column '{inp}' is constant: it excites nothing")
        Ts = float(np.median(np.diff(t)))
        method = options["method"]
        P = self._period(rec, u, Ts, options) if method in ("auto", "periodic") else None
        if method == "periodic" and P is None:
            raise InputError(f"{rec.label}: no period in the metadata ('period') nor in the "
                             f"input '{inp}': give --period S, or --method spa")
        size_options(rec.label, u.size, options)
        try:
            if P is not None:
                est = frf.periodic(u, y, Ts, P)
            elif method == "etfe":
                est = frf.etfe(u, y, Ts, options.get("segment"))
            else:
                est = frf.spa(u, y, Ts, options.get("lags"))
        except ValueError as e:
            raise FitError(f"frf: {rec.label}: {e}") from None
        return self._result(rec, est, inp, out, Ts, method)

    def _result(self, rec, est, inp, out, Ts, asked) -> ExperimentResult:
        from heli_id.kinds.frf.estimator import leakage_warnings

        unit = _gain_unit(rec.unit(out), rec.unit(inp))
        diag = {"method": est.method, "method_asked": asked, "resolution_hz": est.resolution_hz,
                "Ts": Ts, "input": inp, "output": out, "gain_unit": unit,
                "stderr_meaning": "standard deviation of the complex estimate", **est.diagnostics}
        diag["frf"] = {"freq_hz": est.freq_hz.tolist(), "re": np.real(est.G).tolist(),
                       "im": np.imag(est.G).tolist(), "stderr": est.stderr.tolist(),
                       "coherence": est.coherence.tolist()}
        res = ExperimentResult(experiment=self.name, parameters={}, diagnostics=diag)
        res.warnings.extend(w for w in [rec.time_hint()] if w)
        res.warnings.extend(leakage_warnings(est))
        low = float(np.mean(est.coherence < 0.5))
        if est.method != "periodic" and low > 0.5:
            res.warnings.append(f"coherence below 0.5 at {100 * low:.0f} % of the frequencies: "
                                f"{out} is mostly not explained by {inp} there")
        res.notes.append(f"{est.method}: {est.freq_hz.size} frequencies up to "
                         f"{est.freq_hz.max():.3g} Hz, resolution {est.resolution_hz:.3g} Hz")
        res.figures.extend(bode_figures(f"frf_{out}_{inp}", est.freq_hz, est.G, est.stderr,
                                        title=f"{rec.label}: {out}/{inp} ({est.method})",
                                        coherence=est.coherence, unit=unit))
        return res


def _gain_unit(yu: str, uu: str) -> str:
    yu, uu = yu or "1", uu or "1"
    return "1" if yu == uu else (yu if uu == "1" else f"{yu}/{uu}")


def table(result: ExperimentResult) -> tuple[dict, dict]:
    """The CSV columns and metadata of a result of this experiment."""
    d = result.diagnostics
    f = d["frf"]
    G = np.asarray(f["re"]) + 1j * np.asarray(f["im"])
    mag = np.abs(G)
    with np.errstate(divide="ignore"):
        db = 20 * np.log10(mag)
    cols = dict(zip(COLUMNS, (f["freq_hz"], f["re"], f["im"], db,
                              np.degrees(np.unwrap(np.angle(G))), f["stderr"],
                              f["coherence"])))
    meta = {"input": d["input"], "output": d["output"], "method": d["method"],
            "resolution_hz": d["resolution_hz"], "gain_unit": d["gain_unit"], "Ts": d["Ts"],
            "stderr": "standard deviation of the complex estimate"}
    return cols, meta


def json_document(result: ExperimentResult) -> dict:
    d = dict(result.diagnostics)
    frf = d.pop("frf")
    return {"frf": frf, "diagnostics": d, "warnings": list(result.warnings),
            "notes": list(result.notes)}


def read_frf(path: str):
    """An FRF CSV of ``fit frf`` → (freq_hz, G, stderr, metadata)."""
    from heli_id.io.load import load_records

    rec = load_records(path)[0]
    need = ("freq", "re", "im", "stderr")
    missing = [c for c in need if not rec.has(c)]
    if missing:
        raise InputError(f"{path}: not an FRF table of fit frf (no column "
                         f"'{missing[0]}')")
    G = rec.signal("re") + 1j * rec.signal("im")
    return rec.signal("freq"), G, rec.signal("stderr"), dict(rec.meta)


def size_options(label: str, n: int, options) -> None:
    """--segment and --lags against the record's N samples: a segment of 8 to N samples, a
    lag window of 2 to N - 1 (beyond: not an estimate of this record's spectrum)."""
    for key, low, high in (("segment", 8, n), ("lags", 2, n - 1)):
        v = options.get(key)
        if v is not None and not low <= v <= high:
            raise InputError(f"{label}: --{key} {v}: give {low} to {high} samples (the record "
                             f"has {n})")
