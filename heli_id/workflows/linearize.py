"""``heli-id model linearize --report``: the linearisation's Bode plots, over a measured
frequency response (``--frf``, a table of ``fit frf``) where one is given."""

from __future__ import annotations

from typing import Any

import numpy as np

from heli_id.errors import InputError


def linear_document(res: dict[str, Any], command: str, frf_path: str | None = None):
    """The report of ``model linearize --report``: the Bode plot of every channel of the
    linear model; with ``--frf`` (a table of ``fit frf``), the channel it measured drawn
    over the measured response and its band (the model held at the FRF's Ts when the table
    says it, as the sampled rig sees it)."""
    from heli_id.kinds.frf.experiment import read_frf
    from heli_id.kinds.frf import estimator as F
    from heli_id.kinds.ss import zoh
    from heli_id.report.document import Document
    from heli_id.report.figures import bode_figures

    A, B, C, D = (np.asarray(res[k], float) for k in ("A", "B", "C", "D"))
    ins, outs = list(res["inputs"]), list(res["outputs"])
    figs, notes = [], []
    measured = None
    if frf_path:
        f, G, se, meta = read_frf(frf_path)
        key = (str(meta.get("output", "")), str(meta.get("input", "")))
        if key[0] not in outs or key[1] not in ins:
            raise InputError(f"{frf_path}: an FRF of {key[0] or '?'}/{key[1] or '?'}, not a "
                             f"channel of the linear model (outputs {', '.join(outs)}; inputs "
                             f"{', '.join(ins)})")
        measured = (key, f, G, se, meta)
    fgrid = np.logspace(-2, 1, 400)
    for i, y in enumerate(outs):
        for j, u in enumerate(ins):
            if measured and measured[0] == (y, u):
                _, f, G, se, meta = measured
                Ts = meta.get("Ts")
                if isinstance(Ts, (int, float)) and Ts > 0:
                    Ad, Bd = zoh(A, B, float(Ts))
                    Gm = F.response(Ad, Bd, C, D, f, float(Ts))[:, i, j]
                    what = f"linearisation (ZOH at {Ts:g} s)"
                else:
                    Gm = F.response(A, B, C, D, f)[:, i, j]
                    what = "linearisation"
                inside = float(np.mean(np.abs(G - Gm) <= 3 * se))
                notes.append(f"{y}/{u}: the linearisation lies within 3 stderr of the "
                             f"measured FRF at {100 * inside:.0f} % of its {f.size} frequencies")
                figs += bode_figures(f"lin_{y}_{u}", f, G, se, [(what, f, Gm)],
                                     title=f"{y}/{u} against {frf_path}")
            else:
                Gm = F.response(A, B, C, D, fgrid)[:, i, j]
                if np.all(np.abs(Gm) == 0):
                    continue
                figs += bode_figures(f"lin_{y}_{u}", [], [], [], [("linearisation", fgrid, Gm)],
                                     title=f"{y}/{u}: linearisation")
    sp = res["setpoint"]
    settings = [f"setpoint: elev = {sp['elev']:.4g} rad, u1 = {sp['u1']:.4g} MU, "
                f"u2 = {sp['u2']:.4g} MU",
                "poles [1/s]: " + ", ".join(f"{a:.4g}{b:+.4g}j" for a, b in res["poles"])]
    return Document("heli-id model linearize", [("Linear model", settings + notes),
                                                ("Reproduce with", [command])], figs), notes
