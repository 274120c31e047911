"""Data strings shown on a terminal, in Rich or in Markdown keep their characters and lose their powers."""

from __future__ import annotations

from rich.console import Console
from rich.text import Text

from schemas.safe_text import markdown_safe, name_problem, rich_safe, terminal_safe


def test_terminal_safe_escapes_control_and_bidi_characters_visibly() -> None:
    assert terminal_safe("hall\x1b]0;t\x07") == "hall\\x1b]0;t\\x07"
    assert terminal_safe("a\u202eb\nc") == "a\\u202eb\\x0ac"
    assert terminal_safe("plain [p] name") == "plain [p] name"
    assert terminal_safe("one\x1b\ntwo", lines=True) == "one\\x1b\ntwo"


def test_rich_safe_prints_markup_as_written() -> None:
    console = Console(record=True, width=80)
    console.print(rich_safe("lab[p] [bold]x[/bold]\x1b"))
    assert console.export_text().strip() == "lab[p] [bold]x[/bold]\\x1b"
    console.print(Text("[p]"))


def test_markdown_safe_escapes_links_html_and_table_bars() -> None:
    assert markdown_safe("[x](https://e)") == "\\[x\\]\\(https\\://e\\)"
    assert markdown_safe("<b>|") == "\\<b\\>\\|"


def test_name_problem_lists_the_code_points() -> None:
    assert name_problem("hall") is None and name_problem("lab[p]") is None
    assert name_problem("a\x1bb\x07", "building name") == (
        "building name 'a\\x1bb\\x07' holds control or non-printable character(s) U+0007, U+001B")
    assert name_problem("  ", "building name") == "empty building name"
