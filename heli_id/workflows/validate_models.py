"""``heli-id validate PARAMS.toml LOG...``: the parameter file of any model kind on records it
was not fitted to (MATLAB ``compare``), open loop.

The file's kind is what it records (:func:`heli_id.kinds.kind_of`); its typed stored model
(:func:`heli_id.kinds.load`) validates itself on the records: one validation record per log
(per run of a log), as ``diagnostics.validation``.
"""

from __future__ import annotations

from heli_id.io.load import load_records
from heli_id.kinds import load
from heli_id.kinds.base import Validation


def validate_file(path: str, data: list[str], *, t_start=None, t_end=None, x0=None,
                  model=None, columns=None, var=None, command: str = "",
                  setup: str | None = None, typical: bool | None = None,
                  typical_hint: str = "pass typical=True") -> Validation:
    """``heli-id validate PARAMS.toml LOG...``: one :class:`heli_id.kinds.base.Validation`
    whose ``diagnostics.validation`` lists one record per log (per run of a log). ``setup``
    and ``typical`` (the CE150 model's; None: not given, auto and none) are refused for
    another kind's file whatever their value."""
    from heli_id.workflows.simulate import given_options, refuse_rig_options

    stored = load(path, model=model)
    refuse_rig_options(path, stored, given_options(setup=setup, typical=typical))
    records = [r for d in data for r in load_records(d, columns=columns, var=var)]
    extra = {"setup": setup or "auto", "typical": bool(typical), "typical_hint": typical_hint} \
        if stored.kind == "rig" else {}
    window = None if t_start is None and t_end is None else (t_start, t_end)
    out = stored.validate(records, window=window, x0=x0, command=command, **extra)
    if model and stored.kind == "rig":
        out.notes.append(f"--model {model}: the file's own model ({stored.what}), with the "
                         "file's values")
    return out
