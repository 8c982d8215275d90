"""Help text for the terminal: the docstrings are reST (for the reader of the source), the
terminal gets plain text.

:func:`plain` strips inline markup (double backquotes, ``:mod:`` and other roles) and keeps
the shape of what click would otherwise run together: bullet lists become one wrapped item
per line, and indented formula lines stay as they are (click's ``\\b`` marker keeps a
paragraph's line breaks). :func:`examples_epilog` formats a command's examples verbatim.
"""

from __future__ import annotations

import inspect
import re
import textwrap

WIDTH = 76                     # click indents help by 2 and wraps at 78 of 80 columns

_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`(~?)([^`]+?)(?:\s*<[^>`]*>)?`")
_LITERAL = re.compile(r"``(.+?)``")
_BULLET = re.compile(r"^(\s*)([-*•]|\d+[.)])\s+")
_DASH = re.compile(r"^(\s*)([-*•])\s+")
_REFERENCE = re.compile(r"`([^`<]+?)(?:\s*<[^>]*>)?`_")
_INTERPRETED = re.compile(r"(?<![`\w])`([^`]+)`(?![`\w])")


def inline(text: str) -> str:
    """Inline reST markup to plain text: ``x`` → x, :class:`~a.B` → B, :mod:`a.b` → a.b."""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    text = _REFERENCE.sub(r"\1", text)
    text = _LITERAL.sub(r"\1", text)
    text = _INTERPRETED.sub(r"\1", text)
    return re.sub(r"(?<=\S)::$", ":", text.rstrip())


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _list_block(lines: list[str], width: int) -> list[str]:
    """Bullets (and any lead line before them) wrapped one item at a time; lines indented
    deeper than an item's text are formula lines, kept as written."""
    out: list[str] = []
    item: list[str] = []
    lead, hang = "", ""

    def flush():
        if item:
            out.extend(textwrap.wrap(" ".join(item), width, initial_indent=lead,
                                     subsequent_indent=hang, break_on_hyphens=False))
            item.clear()

    for raw in lines:
        m = _BULLET.match(raw)
        if m:
            flush()
            lead = m.group(0)[:len(m.group(1))] + m.group(2) + " "
            hang = " " * len(lead)
            item.append(inline(raw[m.end():]))
        elif item and _indent(raw) > len(hang):
            flush()
            out.append(inline(raw))
            lead = hang
        else:
            if not item and not hang:
                lead = hang = " " * _indent(raw)
            item.append(inline(raw.strip()))
    flush()
    return out


def plain(doc: str | None, width: int = WIDTH) -> str:
    """A reST docstring as click help text."""
    if not doc:
        return ""
    blocks = []
    for para in re.split(r"\n[ \t]*\n", inspect.cleandoc(doc)):
        lines = [ln.rstrip() for ln in para.split("\n") if ln.strip()]
        if not lines:
            continue
        first = _indent(lines[0])
        if all(_indent(ln) > 0 for ln in lines):                       # a formula block
            blocks.append("\b\n" + "\n".join(inline(ln) for ln in lines))
        elif (_BULLET.match(lines[0]) or any(_DASH.match(ln) for ln in lines)
              or any(_indent(ln) > first for ln in lines)):
            blocks.append("\b\n" + "\n".join(_list_block(lines, width)))
        else:
            blocks.append(inline(" ".join(ln.strip() for ln in lines)))
    return "\n\n".join(blocks)


def wrapped_block(paragraphs: list[str], width: int = WIDTH) -> str:
    """Short paragraphs kept apart (one \\b block), each wrapped with a hanging indent."""
    out = []
    for p in paragraphs:
        out.extend(textwrap.wrap(p, width, subsequent_indent="  ", break_on_hyphens=False))
    return "\b\n" + "\n".join(out) if out else ""


def examples_epilog(examples: list[str], title: str = "Examples") -> str:
    """Examples shown verbatim after the options. Long lines are continued with a backslash
    so that each stays a command a user can paste."""
    if not examples:
        return ""
    lines = []
    for ex in examples:
        if ex.startswith("#"):
            lines.extend(textwrap.wrap(ex, WIDTH, initial_indent="  ",
                                       subsequent_indent="  # ", break_on_hyphens=False))
            continue
        lines.extend(_continued(ex))
    return "\b\n" + f"{title} (from the top folder of a clone, on the bundled data):\n" + \
        "\n".join(lines)


def _continued(command: str, width: int = WIDTH) -> list[str]:
    """A long command broken before an option (an option and its value stay together), each
    broken line ending in a backslash; a trailing ``# comment`` goes on a line of its own
    before the command (a backslash inside a comment would not continue the line)."""
    command, _, comment = command.partition(" #")
    head = textwrap.wrap("#" + comment, width, initial_indent="  ", subsequent_indent="  # ",
                         break_on_hyphens=False) if comment.strip() else []
    if head and len(command) + len(comment) + 4 <= width:
        return [f"  {command.rstrip()}  #{comment}"]
    words = re.findall(r"(?:\"[^\"]*\"|'[^']*'|\S)+", command)
    groups: list[str] = []
    for w in words:
        if groups and not w.startswith("-") and groups[-1].startswith("-") \
                and " " not in groups[-1] and not w.startswith("#"):
            groups[-1] += " " + w
        else:
            groups.append(w)
    lines, cur = [], "  "
    for g in groups:
        if len(cur) + len(g) + 2 > width and cur.strip():
            lines.append(cur.rstrip() + " \\")
            cur = "      "
        cur += g + " "
    lines.append(cur.rstrip())
    return head + lines
