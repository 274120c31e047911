"""Data strings on the page as text, never as Markdown.

Streamlit renders Markdown in ``st.markdown``, captions, alerts, progress texts and widget labels, so a name like
``[x](https://...)`` or ``![](https://host/img.png)`` would become a link or fetch a remote image. Every string that
comes from the data (annotator, recording, building and frame names, paths, error messages that quote them) goes
through :func:`esc` (plain text) or :func:`code` (an inline code span) before it is put in Markdown.
"""

from __future__ import annotations

import re

# every ASCII punctuation character may be backslash-escaped in CommonMark; these are the ones Markdown, GitHub
# Markdown or Streamlit's extensions (math, colours, directives) give a meaning to
_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|<>~:$&=\"'^%@])")
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
_AUTOLINK = re.compile(r":/|www\.|@", re.IGNORECASE)  # what the page's link detection looks for
WORD_JOINER = "\u2060"


def plain(value: object) -> str:
    """``value`` as one line of text: control characters (newlines included) become spaces."""
    return _CONTROL.sub(" ", str(value))


def esc(value: object) -> str:
    """``value`` escaped for Markdown: it renders as the same characters, with no link, image, emphasis or HTML.

    Backslash escapes stop Markdown syntax, but the page also turns bare ``https://...``, ``www.`` and
    ``name@host`` text into links after parsing, so a WORD JOINER (U+2060, invisible, no width) goes inside each
    of those patterns too.
    """
    text = _AUTOLINK.sub(lambda m: m.group(0)[0] + WORD_JOINER + m.group(0)[1:], plain(value))
    return _SPECIAL.sub(r"\\\1", text)


def code(value: object) -> str:
    """``value`` as an inline code span (rendered literally; a fence longer than any run of backticks inside)."""
    text = plain(value)
    longest = max((len(m) for m in re.findall(r"`+", text)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if text.startswith("`") or text.endswith("`") or not text.strip() else ""
    return f"{fence}{pad}{text}{pad}{fence}"
