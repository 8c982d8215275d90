"""The stored transfer function of a ``fit tf`` parameter file: :class:`TFModel`.

The file holds, per output (one output: no prefix; several: ``OUTPUT_`` before every key),
``[matrices.num]``, ``[matrices.den]`` (descending powers of s, den_0 = 1), ``[matrices.x0]``
(the estimation record's initial state as the free response's coefficients), and in its fit's
provenance the delay [s], the output offset, whether the offset was estimated and the sample
time. Only this module reads those keys.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_id.errors import InputError
from heli_id.kinds.base import (StoredModel, as_params, as_records, finite_simulation, last_fit,
                                records_validation, windowed)


@dataclass(frozen=True, kw_only=True)
class Channel:
    """One output's transfer function from the input."""

    num: np.ndarray
    den: np.ndarray
    x0: np.ndarray | None          # the free response's coefficients (--x0 fit)
    delay_s: float
    offset: float                  # the output offset [the output's unit]
    offset_estimated: bool
    sample_time_s: float | None    # the estimation record's


def _names(text) -> list[str]:
    from heli_id.experiments.base import names

    return names(text)


@dataclass(frozen=True, kw_only=True)
class TFModel(StoredModel):
    """A SISO (or one-input, several-output) continuous transfer function with its delay,
    output offset and fitted initial state (see the module's docstring)."""

    kind = "tf"
    what = "a transfer function"
    channels: dict[str, Channel]

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "TFModel":
        from heli_id.kinds.tf.experiment import stored_tf

        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: a fit tf parameter file holds its transfer function: "
                             "--model is for grey-box model files")
        prov = last_fit(params, ("tf",))
        if prov is None:
            raise InputError(f"{path}: not a fit tf parameter file (no tf provenance entry)")
        opts, diag = prov.get("options") or {}, prov.get("diagnostics") or {}
        inp = (_names(opts.get("input")) or ["u1"])[0]
        outs = _names(opts.get("output")) or ["y_elev"]
        per = diag.get("outputs") if isinstance(diag.get("outputs"), dict) else {}
        channels = {}
        for o in outs:
            pre = f"{o}_" if len(outs) > 1 else ""
            d = per.get(o, diag) if isinstance(per.get(o, diag), dict) else {}
            mats = stored_tf(path, params, pre, o, d)
            num, den, x0 = mats["num"], mats["den"], mats.get("x0")
            if not all(np.all(np.isfinite(v)) for v in mats.values()):
                raise InputError(f"{path}: the transfer function of {o} holds a non-finite "
                                 "coefficient")
            channels[o] = Channel(num=num, den=den, x0=x0,
                                  delay_s=_number(path, d, "delay_s", 0.0),
                                  offset=_number(path, d, "output_offset", 0.0),
                                  offset_estimated=d.get("offset") == "estimated",
                                  sample_time_s=_number(path, d, "sample_time_s", None))
        return cls(path=path, params=params, inputs=(inp,), outputs=tuple(outs),
                   x0=str(opts.get("x0") or "estimate"), channels=channels)

    # ------------------------------------------------------------------ linear
    @property
    def poles(self) -> np.ndarray:
        return np.concatenate([np.roots(c.den) for c in self.channels.values()])

    @property
    def zeros(self) -> np.ndarray:
        return np.concatenate([np.roots(c.num) if c.num.size > 1 else np.zeros(0)
                               for c in self.channels.values()])

    def freqresp(self, w) -> dict[str, np.ndarray]:
        """Each output's frequency response at ``w`` [rad/s], the delay included."""
        s = 1j * np.asarray(w, float)
        return {o: np.polyval(c.num, s) / np.polyval(c.den, s) * np.exp(-s * c.delay_s)
                for o, c in self.channels.items()}

    def state_space(self):
        """(A, B, C, D, x̄, ū, ȳ): the outputs' transfer functions side by side (one state
        block each, the one input shared), about the output offsets. Delays are not a
        finite state: a delayed model is refused."""
        from scipy.signal import tf2ss

        blocks = []
        for o, c in self.channels.items():
            if c.delay_s:
                raise InputError(f"{self.path}: {o} has an input delay of {c.delay_s:g} s: a "
                                 "delayed transfer function has no finite state to put in a "
                                 "loop")
            blocks.append(tf2ss(c.num, c.den))
        from heli_id.solvers.matfun import block_diag

        A = block_diag(*[b[0] for b in blocks])
        B = np.vstack([b[1] for b in blocks])
        C = block_diag(*[b[2] for b in blocks])
        D = np.vstack([b[3] for b in blocks])
        return A, B, C, D, np.zeros(A.shape[0]), np.zeros(1), \
            np.array([c.offset for c in self.channels.values()])

    # ------------------------------------------------------------------ records
    def _simulate(self, rec, mode: str, measured: bool = True):
        from heli_id.kinds.tf.experiment import simulate_tf
        from heli_id.kinds.validating import same_sample_time

        t = rec.uniform_time(20, "a validation record", any_rate=True)
        T = float(np.median(np.diff(t)))
        u, ys, yh = rec.signal(self.inputs[0]), {}, {}
        for o, c in self.channels.items():
            if mode == "fit":
                if c.x0 is None:
                    raise InputError(f"{self.path}: --x0 fit needs the fitted initial state of "
                                     f"{o} ([matrices.x0]; fit it again with this version)")
                if c.sample_time_s and abs(T - c.sample_time_s) > 1e-6 * T:
                    same_sample_time(rec, c.sample_time_s, T)
            ys[o] = rec.signal(o) if measured or mode == "estimate" else np.zeros_like(u)
            yh[o] = simulate_tf(c.num, c.den, c.delay_s, T, u, ys[o], mode, c.x0, c.offset,
                                c.offset_estimated)
        finite_simulation(self.path, rec.label, t, yh)
        return t, ys, yh

    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        t, _, yh = self._simulate(record, self.simulate_x0(record, x0), measured=False)
        return {"t": t, **yh}

    def validate(self, *records, window=(None, None), x0: str | None = None,
                 command: str = ""):
        from heli_id.kinds.validating import record_figure
        from heli_id.solvers.validation_records import validation_record

        records = as_records(records)
        mode = self.x0_mode(x0)
        recs, figs = [], []
        for rec in windowed(records, *window):
            t, ys, yh = self._simulate(rec, mode)
            r = validation_record(file=rec.label, t=t, y=ys, yhat=yh, x0=mode,
                                  single=len(self.outputs) == 1,
                                  units={o: rec.unit(o) for o in self.outputs})
            recs.append(r)
            figs += [record_figure(f"tf_{o}", r, t, ys[o], yh[o], o, rec.unit(o))
                     for o in self.outputs]
        return records_validation(self, records, recs, figs, command)


def _number(path: str, d: dict, key: str, default):
    v = d.get(key, default)
    if v is None or v == default:
        return default
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{path}: diagnostics {key} = {v!r} is not a number") from None
    if not np.isfinite(x):
        raise InputError(f"{path}: diagnostics {key} = {v!r} is not finite")
    return x


MODEL = TFModel
