"""Quanser encoder offset → e_offset [rad]: the resting attitude, so that e = 0 is horizontal.

The encoders are zeroed at power-up with the arm resting on the table. From a log at rest the
true attitude comes from the accelerometer (e = atan2(ax, √(ay² + az²)), gravity being the
only acceleration at rest), and e_offset = mean(e_acc) − mean(e_encoder); without an IMU the
known resting attitude must be given (metadata ``elev_rest`` [rad], e.g. from an inclinometer),
and e_offset = elev_rest − mean(e_encoder). Standard error: the scatter of the samples over
√(effective number of samples), from block means.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, ParamSpec
from heli_id.report.figures import Figure, Series
from heli_id.experiments.quanser.common import imu_angles
from heli_id.io.params import Parameter


def block_mean_se(x: np.ndarray, blocks: int = 10) -> float:
    b = np.array([c.mean() for c in np.array_split(x, min(blocks, max(2, x.size // 5)))])
    return float(b.std(ddof=1) / math.sqrt(b.size))


class EncoderOffset(Experiment):
    name = "encoder-offset"
    rig_kind = "quanser"
    table_columns = ("t", "elev")

    def gives(self, options):
        return (ParamSpec("e_offset", "rad", "elevation of the resting arm (added to the encoder)"),)

    def _fit(self, records, upstream, options, init):
        rec = records[0]
        rec.require_samples(10, "a rest attitude")
        enc = rec.signal("elev")
        if all(rec.has(f"acc_{c}") for c in "xyz"):
            _, e_acc = imu_angles(rec)
            d = e_acc - enc
            source = "accelerometer"
        elif "elev_rest" in rec.meta:
            d = rec.meta_float("elev_rest") - enc
            source = "given resting attitude"
        else:
            raise InputError(f"{rec.label}: needs IMU columns acc_x, acc_y, acc_z, or the known "
                             "resting attitude as metadata (--set elev_rest=RAD)")
        if np.ptp(enc) > math.radians(1.0):
            raise InputError(f"{rec.label}: the encoder moves by {math.degrees(np.ptp(enc)):.2f}° "
                             "during the log: the arm was not at rest")
        off = float(d.mean())
        se = block_mean_se(d) if d.size >= 10 and np.ptp(d) > 0 else 0.0
        figs = [Figure("rest", "t [s]" if rec.has("t") else "sample [1]", "offset estimate [rad]",
                       [Series(rec.signal("t") if rec.has("t") else np.arange(d.size), d,
                               f"{source} − encoder")], caption="resting attitude")]
        notes = ["the accelerometer's bias shifts the IMU attitude and is not separable from it "
                 "at rest (about 0.3° per 0.05 m/s²): the standard error is the noise's only"] \
            if source == "accelerometer" else []
        return ExperimentResult(self.name, {"e_offset": Parameter(off, "rad", se, self.name)},
                                {"source": source, "e_offset_deg": math.degrees(off)},
                                notes=notes, figures=figs)
