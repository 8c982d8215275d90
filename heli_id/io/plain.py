"""Diagnostics as plain data for TOML and JSON (:func:`json_safe`)."""

from __future__ import annotations

import math
from typing import Any

from heli_id.io.params import clean


def json_safe(obj: Any) -> Any:
    """Diagnostics ready for TOML and JSON: numpy to Python, non-finite floats to strings
    ("nan", "inf") so that both formats carry them."""
    return _finite(clean(obj))          # cleaned once: the walk below meets only Python types


def _finite(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj
