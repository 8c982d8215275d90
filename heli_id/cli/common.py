"""Shared option bundles and error handling for the commands."""

from __future__ import annotations

import functools
import shlex
import sys
from typing import NoReturn

import click

from heli_id.errors import HeliIdError


class SuggestingGroup(click.Group):
    """A group that answers a mistyped command with the nearest names ("did you mean")."""

    def resolve_command(self, ctx, args):
        name = click.utils.make_str(args[0]) if args else ""
        if name and not name.startswith("-") and not ctx.resilient_parsing:
            known = self.list_commands(ctx)
            if name not in known:
                from heli_id.errors import close_matches

                close = close_matches(name, known)
                ctx.fail(f"No such command '{name}'. Did you mean "
                         f"{' or '.join(repr(c) for c in close)}?" if close
                         else f"No such command '{name}' (commands: {', '.join(known)}).")
        return super().resolve_command(ctx, args)


class LazyHelpCommand(click.Command):
    """A command whose help text and epilog (``make_help() -> (help, epilog)``) are built when
    first read, by --help, not at every run: building them imports every experiment."""

    def __init__(self, *args, make_help, **kw):
        self._make_help, self._built = make_help, None
        super().__init__(*args, **kw)

    def _text(self) -> tuple[str, str]:
        if self._built is None:
            self._built = self._make_help()
        return self._built

    help = property(lambda self: self._text()[0], lambda self, value: None)
    epilog = property(lambda self: self._text()[1], lambda self, value: None)


TYPICAL_HINT = "use --typical"      # the rig model's hint for a missing parameter


def note_typical(rig) -> None:
    """Say on stderr which parameters ``--typical`` took from the manual."""
    from heli_id.models.rig import typical_text

    text = typical_text(rig)
    if text:
        click.echo(f"heli-id: note: {text}", err=True)


def refuse(message: str) -> NoReturn:
    click.echo(f"heli-id: error: {message}", err=True)
    sys.exit(1)


def handle_errors(fn):
    """Turn library refusals into one line on stderr and exit status 1."""
    @functools.wraps(fn)
    def wrapper(*args, **kw):
        try:
            return fn(*args, **kw)
        except HeliIdError as e:
            refuse(str(e))
        except OSError as e:          # a folder or file the system refuses: one line too
            where = f"{e.filename}: " if e.filename else ""
            refuse(f"{where}{e.strerror or e} (nothing more was written)")
    return wrapper



def command_line() -> str:
    return "heli-id " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def parse_pairs(values, option: str) -> dict:
    from heli_id.io.csv import parse_assignment

    return dict(parse_assignment(v, option) for v in values)


def parse_init(values) -> dict[str, float]:
    out = {}
    for k, v in parse_pairs(values, "--init").items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise HeliIdError(f"--init {k}={v!r}: the starting value must be a number")
        out[k] = float(v)
    return out


def typed_options(**values) -> dict:
    """The current command's ``values`` (keyed by parameter name), None for each the user left
    at its default: an option typed on the command line counts as given whatever its value
    (``--setup standard`` on a file it does not apply to is refused as ``--setup banked`` is)."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    unset = (ParameterSource.DEFAULT, ParameterSource.DEFAULT_MAP, None)
    return {k: None if ctx.get_parameter_source(k) in unset else v for k, v in values.items()}
