"""The two ways a run can fail, each carrying one line for the user.

``InputError``: the data, a parameter file or an option cannot be used (exit 1).
``FitError``: the input was fine but the fit failed or the result cannot be trusted
(did not converge, parameter at its bound, not identifiable) (exit 1).
The message is a single line naming the file, column or row, and what is wrong.
"""


class HeliIdError(Exception):
    """Base class: a refusal with a one-line explanation."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class InputError(HeliIdError):
    """Input refused: file, column or row, and what is wrong."""


class ArgumentError(InputError, TypeError):
    """A keyword of the Python API missing or of the wrong type: an :class:`InputError` (one
    line, as the command line's refusal of the option) that is also the ``TypeError``
    Python raises for a bad argument."""


class FitError(HeliIdError):
    """The fit failed, or its result cannot be trusted; says what to try."""


def close_matches(name: str, choices, cutoff: float = 0.6, n: int = 2) -> list[str]:
    """The names among ``choices`` a mistyped ``name`` most likely meant (difflib)."""
    import difflib

    return difflib.get_close_matches(name, list(choices), n=n, cutoff=cutoff)


def suggestion(name: str, choices) -> str:
    """" (did you mean 'x'?)" for a mistyped name, or ""."""
    close = close_matches(name, choices)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


def plural(n: int, word: str) -> str:
    """``1 zero``, ``2 zeros``."""
    return f"{n} {word}{'' if n == 1 else 's'}"
