"""Strings from data (folder, building, annotator and recording names) made safe where they are shown.

A folder name is whatever a file system allows: an ``ESC ] 0 ; title BEL`` in it retitles the terminal, a
``[bold]`` in it is Rich markup, a ``<img src=...>`` or ``[x](https://...)`` in it is HTML or a link in a
Markdown dataset card. Three views of one string, each losing nothing a reader needs:

- :func:`terminal_safe`: control and other non-printable characters as visible escapes (``\\x1b``, ``\\u202e``),
  so the text prints as one line and what was there stays readable;
- :func:`rich_safe`: the same, with Rich markup escaped (for text given to ``Console.print``);
- :func:`markdown_safe`: the same, backslash-escaped for Markdown (no link, emphasis, HTML or table cell break).

:func:`name_problem` says why a name (a building's) may not be stored at all: the dataset keeps names as given,
so a stored name must be printable, as annotator names already are (:func:`pipeline.labels.annotator_problem`).
"""

from __future__ import annotations

import re

#: every ASCII punctuation character may be backslash-escaped in CommonMark; these have a meaning in Markdown,
#: GitHub Markdown (tables, autolinks, HTML) or the Hub's card renderer
_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|<>~:$&=\"'^%@])")
NAME_MAX_CHARS = 128


def _escape_char(ch: str) -> str:
    code = ord(ch)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def terminal_safe(value: object, *, lines: bool = False) -> str:
    """``value`` as one printable line: every control or non-printable character (newline, ESC, BEL, a bidi
    override) becomes its visible escape, ``\\x1b`` style; printable text is unchanged. With ``lines``, a
    multi-line text (a report) keeps its newlines and each line is made safe."""
    text = str(value)
    if lines:
        return "\n".join(terminal_safe(line) for line in text.split("\n"))
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else _escape_char(ch) for ch in text)


def rich_safe(value: object) -> str:
    """:func:`terminal_safe`, with Rich markup (``[bold]``, ``[link=...]``) escaped so it prints as written."""
    from rich.markup import escape

    return escape(terminal_safe(value))


def markdown_safe(value: object) -> str:
    """:func:`terminal_safe`, backslash-escaped for Markdown: it renders as the same characters, with no link,
    image, emphasis, HTML tag or table cell break."""
    return _MD_SPECIAL.sub(r"\\\1", terminal_safe(value))


def name_problem(name: str, what: str = "name") -> str | None:
    """Why ``name`` cannot be stored as a name (empty, too long, or holding a control or other non-printable
    character, listed by code point), else None."""
    if not name.strip():
        return f"empty {what}"
    if len(name) > NAME_MAX_CHARS:
        return f"{what} of {len(name)} characters (at most {NAME_MAX_CHARS})"
    bad = sorted({f"U+{ord(ch):04X}" for ch in name if not ch.isprintable()})
    if bad:
        return f"{what} '{terminal_safe(name)}' holds control or non-printable character(s) {', '.join(bad[:5])}"
    return None
