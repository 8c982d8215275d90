"""Quanser IMU noise → R_d (measurement covariance), gyro biases, spectra and their peaks.

Two logs: the helicopter still on the table (motors off) and held at the equilibrium with
the motors running (metadata ``motors: false|true``, or the first record still and the second
running). The measurement vector of the Kalman filter is z = [p_acc, e_acc, ṗ, ė, λ̇]:
accelerometer angles p = atan2(ay, az), e = atan2(ax, √(ay² + az²)), and gyro rates turned into
Euler rates with T(p, e). R_d is the covariance of z about its mean in the running log
(``matrices.R_d``; the still log's as ``R_d_still``); gyro biases are the still log's mean gyro
rates. Each channel's power spectral density (Welch) is plotted and its lines are listed
(``diagnostics.psd_peaks_hz``: rotor vibration lines; report 003 found ≈ 80 Hz and 190 Hz):
a line stands out of the noise floor by the χ² spread of the Welch estimate for its number of
averaged segments, at a false-alarm probability ``--false-alarm`` over the whole spectrum
(:mod:`heli_id.solvers.signals.spectra`). Whiteness of each channel (Box-Pierce).
"""

from __future__ import annotations

import numpy as np

from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, Option, ParamSpec
from heli_id.report.figures import Figure, Series, Table
from heli_id.solvers.uncertainty import block_mean_se
from heli_id.experiments.quanser.common import euler_rates, imu_angles
from heli_id.solvers.residuals import autocorrelation_test
from heli_id.solvers.signals.spectra import spectral_lines, welch_dof
from heli_id.io.params import Parameter

CHANNELS = ("gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z")
Z_NAMES = ["p_acc", "e_acc", "pitch_rate", "elev_rate", "travel_rate"]


def measurement_vector(rec, gyro_bias=(0.0, 0.0, 0.0)):
    p, e = imu_angles(rec)
    dp, de, dl = euler_rates(p, e, *(rec.signal(f"gyro_{c}") - b
                                     for c, b in zip("xyz", gyro_bias)))
    return np.column_stack([p, e, dp, de, dl])


class ImuNoise(Experiment):
    name = "imu-noise"
    rig_kind = "quanser"
    summary = "IMU measurement covariance R_d, spectra, gyro biases"
    listing = 130                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "imu": ("heli-id fit imu-noise {Q}imu_still.csv {Q}imu_running.csv -o imu.toml",
                ()),
    }
    table_columns = ("t",)
    options = (Option("false_alarm", float, 0.01, "probability that noise alone shows a line "
                      "somewhere in a spectrum"),)

    def gives(self, options):
        return tuple(ParamSpec(f"gyro_bias_{c}", "rad/s", f"gyro {c} bias") for c in "xyz")

    def _fit(self, records, upstream, options, init):
        if len(records) != 2:
            raise InputError(f"imu-noise: give two logs, still and motors running (got "
                             f"{len(records)})")
        if not 0 < options["false_alarm"] < 1:
            raise InputError(f"imu-noise: --false-alarm {options['false_alarm']} must lie "
                             "between 0 and 1")
        flags = [r.meta_value("motors") for r in records]
        still, running = (records[1], records[0]) if flags == [True, False] else records
        for r in (still, running):
            r.require_samples(256, "a spectrum")
            for c in CHANNELS:
                r.signal(c)
        # gyro noise is correlated (drift, vibration): the bias's standard error from block means
        params = {f"gyro_bias_{c}": Parameter(float(still.signal(f"gyro_{c}").mean()), "rad/s",
                                              block_mean_se(still.signal(f"gyro_{c}")), self.name)
                  for c in "xyz"}
        Zr, Zs = measurement_vector(running), measurement_vector(still)
        Rd, Rs = np.cov(Zr.T), np.cov(Zs.T)
        figs, lines_by, white, threshold = spectra(still, running, options["false_alarm"])
        psd_peaks = common_lines(lines_by)
        diags = {"psd_peaks_hz": psd_peaks,
                 "psd_peaks_by_channel": {c: [ln.frequency for ln in v] for c, v in lines_by.items()},
                 "psd_line_excess_db": {c: [ln.excess_db for ln in v] for c, v in lines_by.items()},
                 "psd_threshold_db": threshold, "whiteness_p": white,
                 "sample_rate_hz": 1.0 / float(np.median(np.diff(running.signal("t")))),
                 "measurement_vector": Z_NAMES}
        mats = {"R_d": {"value": Rd.tolist(), "unit": "rad^2, (rad/s)^2", "names": Z_NAMES},
                "R_d_still": {"value": Rs.tolist(), "unit": "rad^2, (rad/s)^2", "names": Z_NAMES}}
        tables = [Table("standard deviations", ["measurement", "still", "motors running"],
                        [[n, float(np.sqrt(Rs[i, i])), float(np.sqrt(Rd[i, i]))]
                         for i, n in enumerate(Z_NAMES)])]
        notes = [f"vibration lines at {', '.join(f'{p:.0f}' for p in psd_peaks)} Hz with the "
                 f"motors running (more than {threshold:.1f} dB above the noise floor: "
                 f"false-alarm probability {options['false_alarm']:g} per spectrum)"
                 if psd_peaks else "no spectral line stands out of the noise floor"]
        return ExperimentResult(experiment=self.name, parameters=params, diagnostics=diags,
                                matrices=mats, notes=notes,
                                figures=figs, tables=tables)


def spectra(still, running, alpha: float):
    """Welch spectra of every channel in both logs (figures), the running log's lines, the
    whiteness p-values and the detection threshold over the floor [dB]."""
    from scipy.signal import welch

    figs, lines_by, white, threshold = [], {}, {}, float("nan")
    fs = 1.0 / float(np.median(np.diff(running.signal("t"))))
    for c in CHANNELS:
        series = []
        for label, r in (("still", still), ("motors running", running)):
            x = r.signal(c)
            nper = min(1024, x.size)
            f, P = welch(x - x.mean(), fs=fs, nperseg=nper)
            series.append(Series(f[1:], P[1:], label))
            if r is running:
                lines_by[c], threshold = spectral_lines(f[1:], P[1:], welch_dof(x.size, nper),
                                                        alpha=alpha, min_spacing_hz=5.0)
            white[f"{c}_{'still' if r is still else 'running'}_p"] = \
                autocorrelation_test(x - x.mean())["p_value"]
        unit = running.unit(c)
        figs.append(Figure(f"psd_{c}", "f [Hz]", f"PSD of {c} [({unit})²/Hz]", series,
                           caption=f"{c}: power spectral density", xscale="log", yscale="log"))
    return figs, lines_by, white, threshold


def common_lines(lines_by) -> list[float]:
    """Lines within 3 Hz of each other across channels, merged; those seen in two channels or
    more (a vibration shakes every axis), or every line when none is."""
    allp = sorted(ln.frequency for v in lines_by.values() for ln in v)
    groups: list[list[float]] = []
    for p in allp:
        if not groups or p - groups[-1][-1] > 3.0:
            groups.append([p])
        else:
            groups[-1].append(p)
    return ([float(np.mean(g)) for g in groups if len(g) >= 2]
            or [float(np.mean(g)) for g in groups])
