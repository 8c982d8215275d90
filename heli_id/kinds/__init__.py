"""Model kinds, one package each: ``tf``, ``arx``, ``ss``, ``greybox``, ``hw`` (model fits of
any rig's log), ``rig`` (a rig's merged parameter file), ``frf`` (a measured frequency
response, which is no time-domain model).

A kind is a package ``heli_id/kinds/KIND/``: its estimator, its experiment
(``experiment.py``: ``heli-id fit KIND``, found by :mod:`heli_id.experiments`' registry), and
its stored model, ``model.py``, whose ``MODEL`` is a :class:`heli_id.kinds.base.StoredModel`
subclass. Adding a kind is adding its package: :func:`names` lists the packages that hold a
``model.py`` (nothing imported), :func:`model_class` imports one on first use.

What a parameter file is a model of (:func:`kind_of`) is what it records: the file a model
fit's ``-o`` wrote names its kind (``[heli_id] model_kind``: that fit's file, whatever
upstream rig parameters it carries); a file that names none (a merge, a batch's rig file, a
file of an older version) is the kind of its last model fit (the fit's provenance entry
names it, ``experiment = "tf"``), else — or when the file also holds parameters a rig
experiment identified (not values a fit carried over from its ``--params``, such as a
virtual rig's truth): a rig's merged file that kept a channel's fit — a rig's file
(``rig``), or a grey-box model when a model file is named (``--model``).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from heli_id.errors import InputError

ROOT = Path(__file__).resolve().parent


def names() -> list[str]:
    """The kinds with a stored model (their package holds ``model.py``)."""
    return sorted(p.parent.name for p in ROOT.glob("*/model.py"))


def model_class(kind: str):
    """The stored-model class of ``kind``."""
    if kind not in names():
        raise InputError(f"no model kind '{kind}' (kinds: {', '.join(names())})")
    return importlib.import_module(f"{__name__}.{kind}.model").MODEL


def fitted_kinds() -> tuple[str, ...]:
    """The kinds a fit writes a parameter file of (every kind but the rig's)."""
    return tuple(k for k in names() if k != "rig")


def kind_of(params, model: str | None = None) -> str:
    """What a parameter file is a model of (see the module's docstring)."""
    kinds = fitted_kinds()
    if params.model_kind is not None:             # a model fit's -o file: the fit's kind
        if params.model_kind not in kinds:
            where = next(iter(params.sources.values()), "the parameter file")
            raise InputError(f"{where}: [heli_id] model_kind '{params.model_kind}' is no model "
                             f"kind (kinds: {', '.join(kinds)})")
        return params.model_kind
    prov = next((p for p in reversed(params.provenance) if p.get("experiment") in kinds),
                None)
    if prov is None:
        return "greybox" if model else "rig"
    kind = str(prov["experiment"])
    # a rig's merged file may hold a model fit of one of its channels (a batch's arx run):
    # it is the rig's, unless the fit is a grey-box model's (whose file keeps the upstream
    # parameters it used). Parameters a rig experiment identified mark it; those a fit
    # carried over from a --params file of values (a virtual rig's truth) do not
    from heli_id.experiments import REGISTRY

    if kind != "greybox" and any(p.experiment in REGISTRY and REGISTRY[p.experiment].rig
                                 for p in params.parameters.values()):
        return "greybox" if model else "rig"      # with --model: its values into that model
    return kind


def load(source, *, model: str | None = None):
    """The typed stored model of a parameter file of any kind (a path or a read
    :class:`heli_id.io.params.ParameterSet`); ``model``: a model file or bundled name (a
    grey-box file, or a rig file's values put into that model)."""
    from heli_id.kinds.base import as_params

    params, _ = as_params(source if not isinstance(source, os.PathLike) else os.fspath(source))
    if model and is_rigs_own_model(params, model):
        model = None                    # the file's own model, with the file's values
    return model_class(kind_of(params, model)).from_params(params, model=model)


def is_rigs_own_model(params, model: str) -> bool:
    """Whether ``model`` names the bundled model a Quanser rig's file is a model of itself
    (``quanser``: the same dynamics in the ratios K1, K_g, K2, K_l, d_* a log identifies, which
    the file's physical values give): ``--model quanser`` on that file is then the file as it
    stands, as without ``--model`` (:class:`heli_id.kinds.rig.quanser.QuanserFile`), not the
    grey-box model asking for its ratios by name."""
    from heli_id.models.modelfile import bundled_path, resolve

    if params.model_kind is not None or params.rig_kind != "quanser" or kind_of(params) != "rig":
        return False
    return os.path.samefile(resolve(model), bundled_path("quanser"))
