"""The virtual rigs: simulated experiment logs with known truth, from the model definitions.

Each rig module has ``generate(out, seed, rig_id) -> {file name: path}``; :class:`Folder` is
what they share: the output folder, the metadata every log carries, and the truth file.
"""

from __future__ import annotations

import os
from typing import Any, Mapping


class Folder:
    """A virtual rig's output folder: ``put`` writes a log with the rig's metadata,
    ``truth`` the truth as a parameter file; ``files`` maps each name to its path."""

    def __init__(self, out: str | os.PathLike, meta: Mapping[str, Any]):
        self.out = os.fspath(out)
        os.makedirs(self.out, exist_ok=True)
        self.meta = dict(meta)
        self.files: dict[str, str] = {}

    def path(self, name: str) -> str:
        p = os.path.join(self.out, name)
        self.files[name] = p
        return p

    def put(self, name: str, columns: Mapping[str, Any], extra: Mapping[str, Any] | None = None,
            precision: int = 7) -> None:
        from heli_id.io.csv import write_csv

        write_csv(self.path(name), columns, {**self.meta, **(extra or {})}, precision)

    def truth(self, params) -> None:
        params.write(self.path("truth.toml"))
