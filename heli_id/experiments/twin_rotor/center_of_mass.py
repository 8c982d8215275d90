"""Centre of mass of a twin-rotor part → com_a [m] (from load cell 1), weight [N].

The part rests on two load cells a distance d apart; with reactions F1, F2 the weight is
W = F1 + F2 and the moment balance about cell 1 puts the centre of mass at a = F2·d/W
(b = d − a from cell 2). Several placements (rows, or files) give the mean and its standard
error (sample standard deviation / √n). Columns ``F1``, ``F2`` [N] (``[kgf]``, ``[gf]``
converted); ``d`` [m] a column or metadata.
"""

from __future__ import annotations

import math

import numpy as np

from heli_id.constants import GRAVITY
from heli_id.errors import InputError
from heli_id.experiments.base import Experiment, ExperimentResult, ParamSpec
from heli_id.report.figures import Figure, Series, Table
from heli_id.io.params import Parameter


class CenterOfMass(Experiment):
    name = "center-of-mass"
    rig_kind = "twin-rotor"
    summary = "centre of mass and weight from two load cells"
    listing = 150                # its place in `heli-id fit --help`
    examples = {               # base.Experiment.examples
        "com": ("heli-id fit center-of-mass {T}center_of_mass.csv -o com.toml",
                ()),
    }
    time_series = False
    table_columns = ("F1", "F2")

    def gives(self, options):
        return (ParamSpec("com_a", "m", "centre of mass from load cell 1"),
                ParamSpec("com_b", "m", "centre of mass from load cell 2"),
                ParamSpec("weight", "N", "weight of the part"))

    def _fit(self, records, upstream, options, init):
        F1 = np.concatenate([r.signal("F1") for r in records])
        F2 = np.concatenate([r.signal("F2") for r in records])
        d = np.concatenate([r.value_per_row("d", hint="distance between the load cells, m")
                            for r in records])
        W = F1 + F2
        g = records[0].meta_float("g", GRAVITY)
        if np.any(W <= 0):
            raise InputError(f"{records[0].label}: F1 + F2 must be positive (a weight)")
        a = F2 * d / W
        n = a.size
        if n < 2:
            raise InputError(f"{records[0].label}: one placement: give several for a standard "
                             "error")
        se = lambda x: float(np.std(x, ddof=1) / math.sqrt(x.size))
        params = {"com_a": Parameter(float(a.mean()), "m", se(a), self.name),
                  "com_b": Parameter(float((d - a).mean()), "m", se(d - a), self.name),
                  "weight": Parameter(float(W.mean()), "N", se(W), self.name)}
        k = np.arange(1, n + 1)
        figs = [Figure("placements", "placement [1]", "a [m]",
                       [Series(k, a, "a = F2·d/W", "points"),
                        Series([1, n], [a.mean()] * 2, "mean", "dashed")],
                       caption="centre of mass per placement")]
        table = Table("placements", ["F1 [N]", "F2 [N]", "d [m]", "W [N]", "a [m]"],
                      [[float(x) for x in row] for row in zip(F1, F2, d, W, a)])
        return ExperimentResult(experiment=self.name, parameters=params,
                                diagnostics={"n_placements": int(n),
                                                    "mass_kg": float(W.mean() / g)},
                                figures=figs, tables=[table])
