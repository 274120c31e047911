"""Sections of ``docs/cli.md``, the command reference, from the commands themselves.

    python scripts/cli_docs.py                       # every command's section (to start docs/cli.md over)
    python scripts/cli_docs.py "gonogo-train sweep"  # one command's section, to paste when it is new or changed

``tests/test_docs.py`` fails, naming the command or option, when ``docs/cli.md`` misses one.
"""

from __future__ import annotations

import sys

from clikit.walk import markdown_section, walk
from costmap.cli import app as map_app
from pipeline.cli import app as data_app
from training.cli import app as train_app

TOOLS = {"gonogo-data": data_app, "gonogo-train": train_app, "gonogo-map": map_app}


def main(argv: list[str]) -> int:
    entries = [e for prog, app in TOOLS.items() for e in walk(app, prog)]
    wanted = [e for e in entries if not argv or e.name in argv]
    if argv and len(wanted) != len(argv):
        known = ", ".join(e.name for e in entries)
        print(f"error: {' '.join(argv)}: no such command; one of {known}", file=sys.stderr)
        return 1
    print("\n".join(markdown_section(e) for e in wanted))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
