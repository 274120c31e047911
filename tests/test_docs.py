"""The docs cannot drift from the commands (the sqlite-utils ``tests/test_docs.py`` pattern).

- ``docs/cli.md`` has a section for every command of the three tools, each option of a command is named in its
  section, and no section names a command that does not exist. A failure names exactly what is missing; start the
  section with ``python scripts/cli_docs.py "COMMAND"``.
- Every ``gonogo-*`` line in the shell blocks of the README and the user docs names a real command and only its
  real options (parsed by the command's own parser, nothing run).
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer

from clikit.walk import CommandEntry, walk
from costmap.cli import app as map_app
from pipeline.cli import app as data_app
from training.cli import app as train_app

ROOT = Path(__file__).resolve().parents[1]
CLI_MD = ROOT / "docs" / "cli.md"
TOOLS: dict[str, typer.Typer] = {"gonogo-data": data_app, "gonogo-train": train_app, "gonogo-map": map_app}
COMMANDS: dict[str, CommandEntry] = {e.name: e for prog, app in TOOLS.items() for e in walk(app, prog)}
HEADING = re.compile(r"^### `(gonogo-[a-z]+(?: [a-z-]+)+)`\s*$", re.M)
USER_DOCS = ("README.md", "docs/guide.md", "docs/cli.md", "data/README.md")


def _sections() -> dict[str, str]:
    """Command -> the text of its section (up to the next heading of level 2 or 3)."""
    text = CLI_MD.read_text()
    out: dict[str, str] = {}
    for m in HEADING.finditer(text):
        nxt = re.search(r"^##", text[m.end():], re.M)
        out[m.group(1)] = text[m.end():m.end() + nxt.start()] if nxt else text[m.end():]
    return out


def test_every_command_has_a_section_in_cli_md() -> None:
    missing = sorted(set(COMMANDS) - set(_sections()))
    assert missing == [], (f"docs/cli.md has no section for {missing}; add one "
                           f"(python scripts/cli_docs.py {' '.join(repr(m) for m in missing)})")


def test_no_section_documents_a_command_that_does_not_exist() -> None:
    stale = sorted(set(_sections()) - set(COMMANDS))
    assert stale == [], f"docs/cli.md documents commands that do not exist: {stale}"


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_is_in_its_section(name: str) -> None:
    section = _sections().get(name)
    if section is None:
        pytest.fail(f"docs/cli.md has no section for {name!r}")
    missing = [opt for p in COMMANDS[name].options for opt in p.opts if opt.startswith("--")
               and f"`{opt}`" not in section]
    assert missing == [], f"docs/cli.md, section {name!r}, does not name {missing}"


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_help(name: str) -> None:
    assert COMMANDS[name].help, f"{name} has an empty help text"


def _shell_lines(path: Path) -> list[str]:
    """Commands of the ```bash blocks, continuation lines joined, comments dropped."""
    lines: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", path.read_text(), re.S):
        joined = block.replace("\\\n", " ")
        for raw in joined.splitlines():
            line = raw.split(" #", 1)[0].strip()
            if line.startswith("#"):
                continue
            lines.extend(part.strip() for part in re.split(r"&&|\|", line) if part.strip())
    return lines


def _doc_examples() -> list[tuple[str, str]]:
    out = []
    for doc in USER_DOCS:
        for line in _shell_lines(ROOT / doc):
            words = line.split()
            if words and not words[0].startswith("gonogo-"):  # e.g. CUDA_VISIBLE_DEVICES=1 gonogo-train ...
                words = [w for w in words if "=" not in w or w.startswith("-")]
            if words and words[0] in TOOLS:
                out.append((doc, " ".join(words)))
    return out


DOC_EXAMPLES = _doc_examples()


def test_the_docs_have_examples() -> None:
    assert sum(1 for doc, _ in DOC_EXAMPLES if doc == "README.md") >= 10


@pytest.mark.parametrize(("doc", "line"), DOC_EXAMPLES)
def test_every_example_names_a_real_command_and_real_options(doc: str, line: str) -> None:
    words = shlex.split(line.replace("<", "'<").replace(">", ">'"))
    prog, rest = words[0], words[1:]
    name = prog
    while rest and any(c == f"{name} {rest[0]}" or c.startswith(f"{name} {rest[0]} ") for c in COMMANDS):
        name = f"{name} {rest.pop(0)}"
    if "|" in name or name not in COMMANDS:  # e.g. `gonogo-train gan|invgen|fc` names several
        alternatives = [f"{prog} {c}" for c in (rest[0].split("|") if rest else [])]
        assert name == prog and alternatives and all(a in COMMANDS for a in alternatives), (doc, line)
        return
    command = COMMANDS[name].command
    known = {o for p in command.params for o in [*p.opts, *getattr(p, "secondary_opts", [])]}
    unknown = [w.split("=", 1)[0] for w in rest if w.startswith("--") and w.split("=", 1)[0] not in known
               and w != "--"]
    assert unknown == [], f"{doc}: `{line}` uses options {name} does not have: {unknown}"
