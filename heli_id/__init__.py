"""heli-id: system identification for laboratory helicopter rigs.

The package is a library first; :mod:`heli_id.cli` is a thin command line over it.
Heavy numerical imports happen inside the modules that need them, so that importing
:mod:`heli_id` (and ``heli-id --help``) stays fast.
"""

__version__ = "0.2.0"

from heli_id.errors import FitError, HeliIdError, InputError  # noqa: E402

__all__ = ["__version__", "HeliIdError", "InputError", "FitError"]
