"""The stored ARX model of a ``fit arx`` parameter file: :class:`ArxModel`.

The file holds, per output y and input u, ``[matrices.arx_A_y]`` (A(q), a_0 = 1) and
``[matrices.arx_B_y_u]`` (B(q)) at the model's sample time Ts (the record's, decimated by q),
and in its fit's provenance Ts, the decimation and the operating point the fit took off.
Only this module reads those keys. ARX has no state to choose: its simulation starts from
each record's first samples (``x0`` "data").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_id.errors import InputError
from heli_id.kinds.base import (StoredModel, as_params, as_records, finite_simulation, last_fit,
                                records_validation, windowed)

@dataclass(frozen=True, kw_only=True)
class ArxModel(StoredModel):
    """A(q)·y = Σ B_u(q)·u + e at the sample time ``Ts`` (see the module's docstring)."""

    kind = "arx"
    what = "an ARX model"
    x0_modes = ("data",)
    continuous = False                             # the poles are z's

    A: dict[str, np.ndarray]                       # output -> A(q)
    B: dict[str, dict[str, np.ndarray]]            # output -> input -> B(q)
    Ts: float | None
    decimation: int
    operating_point: dict[str, float]
    options: dict[str, Any]                        # the fit's options, resolved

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
        q = (diag.get("decimation") or {}).get("q", 1) if isinstance(
            diag.get("decimation"), dict) else 1
        op = diag.get("operating_point") if isinstance(diag.get("operating_point"), dict) else {}
        Ts = diag.get("Ts")
        return cls(path=path, params=params, inputs=tuple(inputs), outputs=tuple(outputs),
                   x0="data", A=A, B=B, Ts=float(Ts) if Ts else None,
                   decimation=int(round(float(q))), options=opts,
                   operating_point={k: float(v) for k, v in op.items()
                                    if isinstance(v, (int, float))})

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
    def _simulate(self, rec):
        from heli_id.kinds.arx.experiment import arx_simulate, prepare

        v = prepare(rec, list(self.inputs), list(self.outputs), self.options,
                    q_fixed=self.decimation)
        if self.Ts and abs(v.Ts - self.Ts) > 1e-6 * v.Ts:
            raise InputError(f"{rec.label}: sample time {v.Ts:g} s (decimated by "
                             f"{self.decimation}) differs from the model's {self.Ts:g} s")
        tv = rec.signal("t")[0] + np.arange(v.Y.shape[0]) * v.Ts
        ys = {o: v.Y[:, j] for j, o in enumerate(self.outputs)}
        with np.errstate(over="ignore", invalid="ignore"):      # an overflow is refused below
            yh = {o: arx_simulate(self.A[o], [self.B[o][u] for u in self.inputs], v.Y[:, j],
                                  v.U) for j, o in enumerate(self.outputs)}
        finite_simulation(self.path, rec.label, tv, yh)
        return tv, ys, yh

    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        self.x0_mode(x0)
        t, _, yh = self._simulate(record)
        return {"t": t, **yh}

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = ""):
        from heli_id.kinds.validating import record_figure
        from heli_id.solvers.validation_records import validation_record

        records = as_records(records)
        if x0 not in (None, "data"):
            raise InputError(f"{self.path}: a fit arx parameter file has no initial state to "
                             "choose (the simulation starts from each record's first samples)")
        recs, figs = [], []
        for rec in windowed(records, *window):
            tv, ys, yh = self._simulate(rec)
            r = validation_record(file=rec.label, t=tv, y=ys, yhat=yh, x0="data",
                                  single=len(self.outputs) == 1,
                                  units={o: rec.unit(o) for o in self.outputs})
            recs.append(r)
            figs += [record_figure(f"arx_{o}", r, tv, ys[o], yh[o], o, rec.unit(o))
                     for o in self.outputs]
        return records_validation(self, records, recs, figs, command)


MODEL = ArxModel
