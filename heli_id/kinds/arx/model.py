"""The stored ARX model of a ``fit arx`` parameter file: :class:`ArxModel`.

The file holds, per output y and input u, ``[matrices.arx_A_y]`` (A(q), a_0 = 1) and
``[matrices.arx_B_y_u]`` (B(q)) at the model's sample time Ts (the record's, decimated by q),
and in its fit's provenance Ts, the decimation and the operating point the fit took off
(``diagnostics.operating_point``: the estimation record's ū, ȳ, their units in
``operating_point_units``): every record is simulated about it, y = ȳ + G(u − ū), and
decimated to Ts (a record already at Ts, as ``heli-id simulate`` writes one, as it is).
Only this module reads those keys. Its simulation starts from each record's first samples
(``x0`` "data", the fit's own), from rest (``zero``) or from the past's free response fitted
to the record (``estimate``), as ``fit arx --validate-x0`` (:mod:`heli_id.kinds.arx.validation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_id.errors import InputError
from heli_id.kinds.base import (StoredModel, as_params, as_records, last_fit, records_validation,
                                windowed)

@dataclass(frozen=True, kw_only=True)
class ArxModel(StoredModel):
    """A(q)·y = Σ B_u(q)·u + e at the sample time ``Ts`` (see the module's docstring)."""

    kind = "arx"
    what = "an ARX model"
    x0_modes = ("data", "estimate", "zero", "fit")       # fit: refused, saying why
    open_loop_x0 = "data"                          # the record's first samples start it
    continuous = False                             # the poles are z's

    A: dict[str, np.ndarray]                       # output -> A(q)
    B: dict[str, dict[str, np.ndarray]]            # output -> input -> B(q)
    Ts: float | None
    operating_point: dict[str, float]
    options: dict[str, Any]                        # the fit's options, resolved
    signal_units: dict[str, str] = field(default_factory=dict)   # operating_point_units

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "ArxModel":
        from heli_id.experiments.base import names
        from heli_id.kinds.arx.experiment import Arx, stored_arx

        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: a fit arx parameter file: no --model (it is the model)")
        prov = last_fit(params, ("arx",))
        if prov is None:
            raise InputError(f"{path}: not a fit arx parameter file (no arx provenance entry)")
        opts = dict(Arx().resolve_options(prov.get("options") or {}))
        diag = prov.get("diagnostics") or {}
        inputs, outputs = names(opts["input"]), names(opts["output"])
        A, B = {}, {}
        for o in outputs:
            A[o], Bs = stored_arx(path, params, o, inputs)
            B[o] = dict(zip(inputs, Bs))
            if not all(np.all(np.isfinite(v)) for v in [A[o], *Bs]):
                raise InputError(f"{path}: the ARX polynomials of {o} hold a non-finite entry")
        op = diag.get("operating_point") if isinstance(diag.get("operating_point"), dict) else {}
        op = {k: float(v) for k, v in op.items()
              if isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)}
        lacking = [c for c in [*inputs, *outputs] if c not in op]
        if lacking:
            raise InputError(f"{path}: the arx provenance's diagnostics.operating_point has no "
                             f"finite value of {', '.join(lacking)}: the model was fitted about "
                             "the estimation record's operating point and is simulated about it")
        Ts = diag.get("Ts")
        if not isinstance(Ts, (int, float)) or isinstance(Ts, bool) or not 0 < Ts < np.inf:
            raise InputError(f"{path}: the arx provenance's diagnostics.Ts is {Ts!r}: an ARX "
                             "model runs at its sample time (a positive number of seconds)")
        return cls(path=path, params=params, inputs=tuple(inputs), outputs=tuple(outputs),
                   x0="data", A=A, B=B, Ts=float(Ts),
                   options=opts, operating_point=op, signal_units={
                       k: str(v) for k, v in (diag.get("operating_point_units") or {}).items()}
                   if isinstance(diag.get("operating_point_units"), dict) else {})

    def units(self) -> dict[str, str]:
        """The units of the signals the fit recorded with its operating point."""
        return dict(self.signal_units)

    # ------------------------------------------------------------------ linear
    @property
    def poles(self) -> np.ndarray:
        """The discrete poles (z) of every output's A(q)."""
        return np.concatenate([np.roots(a) for a in self.A.values()])

    @property
    def zeros(self) -> np.ndarray:
        return np.concatenate([np.roots(np.trim_zeros(b, "f")) if np.count_nonzero(b) > 1
                               else np.zeros(0) for bs in self.B.values() for b in bs.values()])

    def freqresp(self, w) -> dict[str, np.ndarray]:
        """Each output/input pair's frequency response at ``w`` [rad/s] (z = e^{jwTs})."""
        if not self.Ts:
            raise InputError(f"{self.path}: the ARX model records no sample time")
        zi = np.exp(-1j * np.asarray(w, float) * self.Ts)       # z^-1
        return {f"{o}/{u}": np.polyval(b[::-1], zi) / np.polyval(self.A[o][::-1], zi)
                for o, bs in self.B.items() for u, b in bs.items()}

    def state_space(self):
        """(A, B, C, D, x̄, ū, ȳ) in continuous time (a single input and output): the
        polynomials' state-space form taken to continuous time through the matrix
        logarithm, about the fit's operating point."""
        from scipy.linalg import logm
        from scipy.signal import tf2ss

        if len(self.inputs) != 1 or len(self.outputs) != 1:
            raise InputError(f"{self.path}: an ARX model of {len(self.inputs)} inputs and "
                             f"{len(self.outputs)} outputs: the loop takes one of each")
        (o,), (u,) = self.outputs, self.inputs
        Aq, Bq = self.A[o], self.B[o][u]
        n = Aq.size - 1
        b = np.r_[Bq, np.zeros(max(0, n + 1 - Bq.size))][:n + 1]
        Ad, Bd, Cd, Dd = tf2ss(b, Aq)
        ev = np.linalg.eigvals(Ad)
        if np.any(np.abs(ev) >= 1) or np.any(np.isclose(ev.real, 0) & np.isclose(ev.imag, 0)):
            raise InputError(f"{self.path}: the ARX model is unstable or has a pole at z = 0: "
                             "it has no continuous-time equivalent to put in a loop")
        if not self.Ts:
            raise InputError(f"{self.path}: the ARX model records no sample time")
        Ts = self.Ts
        Ac = np.real(logm(Ad)) / Ts
        Bc = np.linalg.solve(Ad - np.eye(n), Ac @ Bd)
        return Ac, Bc, Cd, Dd, np.zeros(n), np.array([self.operating_point.get(u, 0.0)]), \
            np.array([self.operating_point.get(o, 0.0)])

    # ------------------------------------------------------------------ records
    def _simulate(self, rec, x0: str | None = None, figures: bool = False):
        """The model on one record by ``x0`` (the module's docstring): (t, measured,
        simulated), or with ``figures`` its ValidationRecord and figures."""
        from heli_id.kinds.arx.experiment import prepare
        from heli_id.kinds.arx.validation import arx_on_record, arx_validation, check_x0

        mode = check_x0(self.x0_mode(x0), "--x0", self.path)
        v = prepare(rec, list(self.inputs), list(self.outputs), self.options,
                    model=(self.Ts, [self.operating_point[u] for u in self.inputs],
                           [self.operating_point[o] for o in self.outputs]))
        out = (arx_validation if figures else arx_on_record)(
            rec, v, self.A, self._b_lists(), self.outputs, self.Ts, mode, source=self.path)
        return out if figures else (*out, {u: v.u0[k] + v.U[:, k]
                                           for k, u in enumerate(self.inputs)})

    def _b_lists(self) -> dict[str, list[np.ndarray]]:
        """Each output's B_j(q) in the order of the inputs."""
        return {o: [self.B[o][u] for u in self.inputs] for o in self.outputs}

    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        """From the record's first samples (its outputs' past), or from rest when the
        record holds only the inputs (``heli-id simulate FILE INPUTS.csv``)."""
        t, _, yh, u = self._simulate(record, self.simulate_x0(record, x0))
        return {"t": t, **u, **yh}

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = ""):
        records = as_records(records)
        recs, figs = [], []
        for rec in windowed(records, *window):
            r, f = self._simulate(rec, x0, figures=True)
            recs.append(r)
            figs += f
        return records_validation(self, records, recs, figs, command)


MODEL = ArxModel
