"""The stored state-space model of a ``fit ss`` parameter file: :class:`SSModel`.

The matrices' layout is :mod:`heli_id.kinds.ss.file`'s (A, B, C, D, K, x0, u0, y0, delay,
with the states', inputs' and outputs' names), read and checked there (shapes, sample time;
finiteness and magnitude by :func:`heli_id.io.params.read_params`); only the state-space
kind reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.errors import InputError
from heli_id.kinds.base import (StoredModel, as_params, as_records, finite_simulation, last_fit,
                                records_validation, windowed)


@dataclass(frozen=True, kw_only=True)
class SSModel(StoredModel):
    """x' = A·x + B·(u − u0) (delays per input), y = C·x + D·(u − u0) + y0; continuous (exact
    ZOH at each record's sample time) or discrete at its own."""

    kind = "ss"
    what = "a state-space model"
    stored: object                     # heli_id.kinds.ss.file.StoredModel

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "SSModel":
        from heli_id.kinds.ss.file import from_matrices, repeated_parameters

        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: a fit ss parameter file holds its matrices: --model is "
                             "for grey-box model files")
        prov = last_fit(params, ("ss",)) or {}
        stored = from_matrices(params.matrices, path)
        repeated_parameters(stored, params.parameters, path)
        return cls(path=path, params=params, inputs=tuple(stored.inputs),
                   outputs=tuple(stored.outputs),
                   x0=str((prov.get("options") or {}).get("x0") or "estimate"), stored=stored)

    # ------------------------------------------------------------------ linear
    @property
    def continuous(self) -> bool:
        return self.stored.model.setup.continuous

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.stored.model.A)

    @property
    def zeros(self) -> np.ndarray:
        """The transmission zeros of a square model (generalised eigenvalues of the Rosenbrock
        pencil); none for a non-square one."""
        from scipy.linalg import eigvals

        m = self.stored.model
        if m.B.shape[1] != m.C.shape[0]:
            return np.zeros(0)
        n = m.A.shape[0]
        P = np.block([[m.A, m.B], [m.C, m.D]])
        E = np.block([[np.eye(n), np.zeros_like(m.B)], [np.zeros_like(m.C), np.zeros_like(m.D)]])
        z = eigvals(P, E)
        return z[np.isfinite(z)]

    def freqresp(self, w) -> np.ndarray:
        """G(jw) (or G(e^{jwTs}) for a discrete model), shape (len(w), outputs, inputs)."""
        m = self.stored.model
        n = m.A.shape[0]
        w = np.asarray(w, float)
        s = 1j * w if self.continuous else np.exp(1j * w * m.setup.Ts)
        return np.array([m.C @ np.linalg.solve(sk * np.eye(n) - m.A, m.B) + m.D for sk in s])

    def state_space(self):
        m = self.stored.model
        if not self.continuous:
            raise InputError(f"{self.path}: a discrete state-space model: the loop takes a "
                             "continuous one (fit ss --time continuous)")
        if np.any(self.stored.delays_s):
            raise InputError(f"{self.path}: the model has input delays: no finite state to put "
                             "in a loop")
        return m.A, m.B, m.C, m.D, np.zeros(m.A.shape[0]), np.asarray(self.stored.u0, float), \
            np.asarray(m.offset, float)

    # ------------------------------------------------------------------ records
    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        from heli_id.kinds.ss.experiment import shift
        from heli_id.kinds.ss.file import at_sample_time, simulate_record

        mode = self.simulate_x0(record, x0)
        t = record.uniform_time(2, "a state-space simulation", any_rate=True)
        Ts = float(np.median(np.diff(t)))
        U = np.column_stack([record.signal(u) for u in self.inputs])
        Y = np.column_stack([record.signal(y) for y in self.outputs]) if mode == "estimate" \
            else np.zeros((t.size, len(self.outputs)))
        m = at_sample_time(self.stored, Ts, record.label)
        d = [int(round(s / Ts)) for s in self.stored.delays_s]
        yh = simulate_record(m, shift(U - self.stored.u0, d), Y, mode, self.stored.x0_fit)
        out = {o: yh[:, j] for j, o in enumerate(self.outputs)}
        finite_simulation(self.path, record.label, t, out)
        return {"t": t, **out}

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = ""):
        from heli_id.kinds.ss.experiment import validate_model

        records = as_records(records)
        mode = self.x0_mode(x0)
        st = self.stored
        Ts = st.model.setup.Ts
        delays = [int(round(s / Ts)) for s in st.delays_s] if Ts else [0] * len(self.inputs)
        figs: list = []
        recs = validate_model(st.model, windowed(records, *window), list(self.inputs),
                              list(self.outputs), st.u0, delays, Ts, t_start=None, t_end=None,
                              x0=mode, x0_fit=st.x0_fit, figures=figs, source=self.path)
        return records_validation(self, records, recs, figs, command)


MODEL = SSModel
