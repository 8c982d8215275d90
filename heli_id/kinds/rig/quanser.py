"""The stored rig model of a Quanser 3-DOF parameter file (the experiment chain's merged file,
or a virtual rig's truth): :class:`QuanserFile`.

The one Quanser model, :mod:`heli_id.models.quanser` (its CasADi dynamics; what the file does
not hold, :func:`heli_id.models.quanser.complete` fills: point-mass inertias, no damping, dead
band or centre-of-gravity offset), with the file's values — K_f, V_dz, the geometry, J_p, J_e,
J_lambda, the dampings B_*, e_c — driven by a record's v_f, v_b [V] (columns or metadata levels).
Its outputs are the encoders' pitch, elev, travel [rad]: pitch and travel as the model's
angles, elev = e − e_offset (the encoders are zeroed with the arm on the table; fit
encoder-offset gives e_offset). The file's K1–K3 and V_s0 are not read: they follow from these.

``simulate``: from the record's first measured angles at rest (``x0="data"``; an angle the
record does not hold starts at its encoder's zero), or from the state estimated on it
(``"estimate"``). ``validate``: as the CE150's :class:`heli_id.kinds.rig.model.RigFile` — the
initial angles and rates of the measured axes estimated on each record (the grey-box engine,
nothing else free), fit % per output of the simulation. ``poles``, ``zeros``, ``freqresp``,
``state_space``: the hover linearisation (p = e = 0, :func:`heli_id.models.quanser.linearize`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from heli_id.errors import InputError
from heli_id.io.plain import json_safe
from heli_id.kinds.base import Validation, as_params, file_hashes
from heli_id.kinds.rig.common import (RigRecords, estimated_run, not_a_rig_file,
                                      output_checks, validation_json)
from heli_id.models import quanser

RATES = tuple(f"{s}_rate" for s in quanser.OUTPUTS)
#: the outputs that integrate in open loop (a closed-loop log drifts from their simulation)
DRIFTING = ("pitch", "travel")
DRIFT_HINT = ("as the open-loop simulation of a closed-loop log does; fit greybox --horizon "
              "is the check for it")


def drifting(names, Y, pred, fit) -> list[str]:
    """The integrating outputs (pitch, travel) the simulation drifts from: fitting no better
    than their mean, or ending (the record's last quarter, RMS) further from the log than a
    fifth of the output's spread — as an open-loop simulation of a closed-loop log does."""
    out = []
    for j, n in enumerate(names):
        if n not in DRIFTING:
            continue
        end = np.array_split(Y[:, j] - pred[:, j], 4)[-1]
        if not fit[n] > 0 or np.sqrt(np.mean(end ** 2)) > 0.2 * np.std(Y[:, j]):
            out.append(n)
    return out


def measured(rec) -> list[str]:
    """The encoders' outputs the record holds, refused in one line when none."""
    names = [n for n in quanser.OUTPUTS if rec.has(n)]
    if not names:
        rig = rec.meta_value("rig")
        raise InputError(f"{rec.label}: holds none of elev, pitch, travel (the Quanser "
                         "model's encoders) to compare with the model"
                         + (f": a record of rig '{rig}'" if isinstance(rig, str) else ""))
    return names


@dataclass(frozen=True, kw_only=True)
class QuanserFile(RigRecords):
    """A Quanser 3-DOF parameter file as a model (see the module's docstring)."""

    what = "the Quanser 3-DOF model"
    x0_modes = ("estimate", "data")

    values: dict = field(default_factory=dict)    # the model's values, completed

    @classmethod
    def from_params(cls, source, *, model: str | None = None) -> "QuanserFile":
        from heli_id.kinds import kind_of
        from heli_id.models.rig import quanser_values

        params, path = as_params(source)
        if model:
            raise InputError(f"{path}: with --model the file's values go to that model (a "
                             "grey-box model, not the Quanser rig's)")
        if kind_of(params) != "rig":
            raise InputError(not_a_rig_file(params, path))
        vals = quanser.complete(quanser_values(params, path))
        vals.setdefault("e_offset", 0.0)
        return cls(path=path, params=params, inputs=quanser.INPUTS, outputs=quanser.OUTPUTS,
                   x0="estimate", values=vals)

    def units(self) -> dict[str, str]:
        return {**{s: "rad" for s in quanser.OUTPUTS}, **{s: "rad/s" for s in RATES}}

    def _q(self) -> list[float]:
        """The parameter vector of :func:`heli_id.models.quanser.encoder_model`."""
        return [float(self.values[k]) for k in quanser.PARAMS] + [float(self.values["e_offset"])]

    def _rest(self, rec) -> np.ndarray:
        """The model's state at the record's first measured angles, at rest."""
        x = np.zeros(6)
        for i, name in enumerate(quanser.OUTPUTS):
            x[i] = rec.signal(name)[0] if rec.has(name) else 0.0
        x[1] += self.values["e_offset"]
        return x

    def _estimate(self, rec, t, U, x0: str = "estimate"):
        """The outputs the record holds, the simulation from the initial state estimated on it
        (the angles and rates of its measured axes; ``x0`` data: the rates alone, the angles
        held at their first measured values) and that state."""
        names = measured(rec)
        Y = np.column_stack([rec.signal(n) for n in names])
        seen = [s in names for s in quanser.OUTPUTS]
        free = ([False] * 3 if x0 == "data" else seen) + seen
        f, h = quanser.encoder_model(tuple(names))
        pnames = quanser.PARAMS + ("e_offset",)
        pred, x0 = estimated_run(f, h, pnames, dict(zip(pnames, self._q())),
                                 {**quanser.UNITS, "e_c": "rad"}, t, U, Y, self._rest(rec),
                                 free, rec.label, quanser.STATES, ["rad"] * 3 + ["rad/s"] * 3)
        return names, Y, pred, x0

    def simulate(self, record, x0: str | None = None) -> dict[str, np.ndarray]:
        """The model on the record's v_f, v_b from its first measured angles at rest (``x0``
        "data", the default) or from the state estimated on it ("estimate"): t, the encoders'
        pitch, elev, travel and the rates."""
        mode = x0 or "data"
        if mode not in self.x0_modes:
            raise InputError(f"simulate: --x0 {mode}: {self.what} starts from the record's "
                             "first angles at rest (data) or from the state estimated on it "
                             "(estimate)")
        t = record.uniform_time()
        U = self._voltages(record)
        start = self._estimate(record, t, U)[3] if mode == "estimate" else self._rest(record)
        X = self._run(t, U, start)
        out = {"t": t, **{n: X[:, i] for i, n in enumerate(quanser.OUTPUTS)},
               **{n: X[:, 3 + i] for i, n in enumerate(RATES)}}
        out["elev"] = out["elev"] - self.values["e_offset"]
        return out

    def _run(self, t, U, x0) -> np.ndarray:
        """The states (N×6) from ``x0`` on the voltages ``U`` (N×2): the model's RK4 step."""
        return quanser.open_loop(quanser.step(float(t[1] - t[0])),
                                 quanser.param_vector(self.values), x0, U)

    @staticmethod
    def _voltages(rec) -> np.ndarray:
        return np.column_stack([rec.signal_or_level(k) for k in quanser.INPUTS])

    def validate_record(self, rec, *, setup: str = "auto", typical: bool = False,
                        command: str = "", typical_hint: str = "",
                        x0: str = "estimate") -> Validation:
        """The Quanser model on one record (cut already), its initial state by ``x0``."""
        if setup != "auto" or typical:
            raise InputError(f"{self.path}: --setup and --typical are the CE150's; the Quanser "
                             "model has one set-up and takes what the file lacks from the "
                             "model's defaults")
        measured(rec)
        t = rec.uniform_time()
        U = self._voltages(rec)
        names, Y, pred, x_start = self._estimate(rec, t, U, x0)
        vs, vd = U[:, 0] + U[:, 1], U[:, 0] - U[:, 1]
        diags = {"fit_percent": {}, "rmse": {}, "fit_percent_kind": "simulation"}
        figs, warns = output_checks(diags, rec, t, names, Y, pred, "rad",
                                    {"elev": (vs, "v_f+v_b"), "pitch": (vd, "v_f-v_b"),
                                     "travel": (vd, "v_f-v_b")})
        drift = drifting(names, Y, pred, diags["fit_percent"])
        if drift:
            warns.append(f"{rec.label}: {', '.join(drift)} "
                         f"{'drift' if len(drift) > 1 else 'drifts'} from the log, {DRIFT_HINT}")
        diags["x0"] = dict(zip(quanser.STATES, x_start.tolist()))
        diags["validation"] = [validation_json(rec, t, names, Y, pred, x0)]
        return Validation(json_safe(diags), figs, warns, file_hashes(self.path, rec.path),
                          command, [self.gains_note()])

    def gains_note(self) -> str:
        """The hover gains the model's values give, beside those the file records (fit
        flight-dynamics identifies them directly; the model does not read them)."""
        lin = quanser.linearize(self.values)
        ps = self.params.parameters
        return "the Quanser model at hover: " + ", ".join(
            f"{k} = {lin[k]:.4g} {quanser.UNITS[k]}"
            + (f" (the file's {ps[k].value:.4g})" if k in ps else "") for k in ("K1", "K2", "K3"))

    # ------------------------------------------------------------------ linear, at hover
    def state_space(self):
        """(A, B, C, D) about hover and the operating point: state 0, the hover voltages, the
        encoders' readings there."""
        lin = quanser.linearize(self.values)
        C = np.eye(3, 6)
        return lin["A"], lin["B"], C, np.zeros((3, 2)), np.zeros(6), np.asarray(lin["u0"]), \
            np.array([0.0, -self.values["e_offset"], 0.0])

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.state_space()[0])

    @property
    def zeros(self) -> np.ndarray:
        """None: the model has 2 inputs and 3 outputs (no square transfer matrix)."""
        return np.zeros(0)

    def freqresp(self, w) -> np.ndarray:
        """G(jw) about hover, shape (len(w), 3 outputs, 2 inputs)."""
        A, B, C, D = self.state_space()[:4]
        return np.array([C @ np.linalg.solve(1j * wk * np.eye(6) - A, B) + D
                         for wk in np.asarray(w, float)])
