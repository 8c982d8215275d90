"""Quanser encoder offset → e_offset [rad]: the resting attitude, so that e = 0 is horizontal.

The encoders are zeroed at power-up with the arm resting on the table. From a log at rest the
true attitude comes from the accelerometer (e = atan2(ax, √(ay² + az²)), gravity being the
only acceleration at rest), and e_offset = mean(e_acc) − mean(e_encoder); without an IMU the
known resting attitude must be given (metadata ``elev_rest`` [rad], e.g. from an inclinometer,
with its uncertainty ``elev_rest_stderr``), and e_offset = elev_rest − mean(e_encoder).

Standard error: the noise, from the block-mean scatter of the samples; the encoder's
resolution q/√12 when it does not move at all (its quantisation error does not average out;
q = 2π/4096 rad, the Quanser's elevation encoder, unless the metadata ``elev_counts`` says);
and, from the accelerometer, its bias, which at rest cannot be separated from the attitude.
A bias b per axis turns the attitude by δe = (r·bx − ax·(ay·by + az·bz)/r)/g², r = √(ay² +
az²): for independent biases of standard uncertainty σ_b that is σ_e = σ_b/g. σ_b is the
option ``--acc-bias`` (a MEMS accelerometer after its factory trim: 0.1 m/s²; give the
figure of yours), raised to the bias the log itself shows: the mean acceleration's magnitude
differs from g by the bias's component along gravity.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.constants import GRAVITY
from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec
from heli_id.experiments.quanser.common import encoder_quantum, imu_angles
from heli_id.solvers.uncertainty import block_mean_se
from heli_id.io.params import Parameter
from heli_id.report.figures import Figure, Series


class EncoderOffset(Experiment):
    name = "encoder-offset"
    rig_kind = "quanser"
    summary = "resting attitude (encoder zero) e_offset"
    listing = 80                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "offset": ("heli-id fit encoder-offset {Q}rest.csv -o offset.toml",
                   ()),
    }
    table_columns = ("t", "elev")
    options = (Option("acc_bias", float, 0.1, "standard uncertainty of the accelerometer's bias "
                      "per axis [m/s²] (it cannot be told from the attitude at rest)"),)

    def gives(self, options):
        return (ParamSpec("e_offset", "rad", "elevation of the resting arm (added to the encoder)"),)

    def _fit(self, records, upstream, options, init):
        rec = self.one_record(records, "log at rest")
        rec.require_samples(10, "a rest attitude")
        enc = rec.signal("elev")
        if np.ptp(enc) > math.radians(1.0):
            raise InputError(f"{rec.label}: the encoder moves by {math.degrees(np.ptp(enc)):.2f}° "
                             "during the log: the arm was not at rest")
        parts = {}
        if all(rec.has(f"acc_{c}") for c in "xyz"):
            _, e_acc = imu_angles(rec)
            d = e_acc - enc
            source = "accelerometer"
            parts["acc_bias"], note = self._bias(rec, options["acc_bias"])
        elif rec.has_meta("elev_rest"):
            d = rec.meta_float("elev_rest") - enc
            source = "given resting attitude"
            parts["elev_rest"] = rec.meta_float("elev_rest_stderr", 0.0)
            note = ("the given resting attitude is taken as exact" if not parts["elev_rest"]
                    else f"the given resting attitude carries ± {parts['elev_rest']:.3g} rad")
        else:
            raise InputError(f"{rec.label}: needs IMU columns acc_x, acc_y, acc_z, or the known "
                             "resting attitude as metadata (--set elev_rest=RAD)")
        parts["noise"] = block_mean_se(d) if np.ptp(d) > 0 else 0.0
        if np.ptp(enc) == 0:
            parts["encoder_resolution"] = encoder_quantum(rec, "elev") / math.sqrt(12)
        parts = {k: v for k, v in parts.items() if v > 0}
        se = math.sqrt(sum(v * v for v in parts.values()))
        off = float(d.mean())
        t = rec.signal("t") if rec.has("t") else np.arange(d.size)
        figs = [Figure("rest", "t [s]" if rec.has("t") else "sample [1]", "offset estimate [rad]",
                       [Series(t, d, f"{source} − encoder")], caption="resting attitude")]
        diags = {"source": source, "e_offset_deg": math.degrees(off),
                 "stderr_parts_rad": parts}
        return ExperimentResult(experiment=self.name,
                                parameters={"e_offset": Parameter(off, "rad", se, self.name)},
                                diagnostics=diags, notes=[note], figures=figs)

    @staticmethod
    def _bias(rec, sigma_b: float):
        """(σ_e from the accelerometer bias, the note that says so)."""
        g = rec.meta_float("g", GRAVITY)
        a = np.array([rec.signal(f"acc_{c}").mean() for c in "xyz"])
        seen = abs(float(np.linalg.norm(a)) - g)
        used = max(sigma_b, seen)
        more = (f" (the log's mean acceleration differs from g by {seen:.3g} m/s², more than "
                f"--acc-bias {sigma_b:g}: that is used)" if seen > sigma_b else "")
        return used / g, (f"the accelerometer's bias cannot be told from the attitude at rest: "
                          f"the standard error includes {math.degrees(used / g):.2f}° for a bias "
                          f"of {used:.3g} m/s² per axis{more}; a known resting attitude "
                          "(--set elev_rest=RAD, from an inclinometer) removes it")
