"""The command lines of the docs' fenced bash blocks, parsed the way the shell reads them
(tests/foundation/test_docs_commands.py checks them; tests/graph/test_own_arm.py runs the
README's "Your own arm" block for real).

A block is a fresh shell in the repository root: its ``cd``s move the working directory, a
``source .venv/bin/activate`` activates the venv, and a plain ``cp SOURCE DEST`` gives every
later command of the block the file DEST (``DocCommand.copies``): the README's examples copy a
shipped file and go on with the copy. :func:`materialise_copies` makes those files in a
scratch directory, where such a command is checked and run.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

from tests.foundation._support import REPO_ROOT

DOCS = (REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").glob("*.md")))
SHELL_LANGUAGES = frozenset({"bash", "sh", "shell"})
_FENCE = re.compile(r"^\s*```\s*([\w+-]*)\s*$")
ASSIGNMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")
_OPERATORS = frozenset({"&&", "||", ";", "|", "&"})
PLACEHOLDERS = {"<sweep-id>": "latest"}
"""Placeholders of the docs and what the real runs put there (bags/latest is the sweep)."""
COLCON_PRODUCTS = {("ros2_ws", "install/setup.bash")}
"""Files a doc sources that a build creates: (working directory, path)."""


@dataclass(frozen=True)
class DocCommand:
    """One simple command of a doc's bash block, with the shell state before it."""

    where: str
    text: str
    argv: tuple[str, ...]
    cwd: str = "."
    """Working directory relative to the repository root (after the block's ``cd``s)."""
    activated: bool = False
    """A ``source .venv/bin/activate`` came before it in its block."""
    copies: tuple[tuple[str, str], ...] = ()
    """(source, destination) of the block's ``cp`` commands before it, in order."""

    def __str__(self) -> str:
        return f"{self.where}: {self.text}"


def _shell_words(line: str) -> list[str]:
    lexer = shlex.shlex(line, posix=True, punctuation_chars="&|;")
    lexer.whitespace_split = True
    lexer.commenters = "#"
    return list(lexer)


def is_plain_copy(argv: tuple[str, ...] | list[str]) -> bool:
    """``cp SOURCE DEST`` without options: the one form of cp the docs use."""
    return len(argv) == 3 and argv[0] == "cp" and not any(a.startswith("-") for a in argv[1:])


def commands_of_text(text: str, *, doc: str, first_line: int = 1) -> list[DocCommand]:
    """Simple commands of every fenced bash/sh block in a Markdown text, in order
    (``first_line``: the text's first line number in the doc)."""
    found: list[DocCommand] = []
    language: str | None = None  # the open block's language, None outside blocks
    cwd, activated, pending, start = ".", False, "", 0
    copies: tuple[tuple[str, str], ...] = ()
    for number, line in enumerate(text.splitlines(), first_line):
        fence = _FENCE.match(line)
        if fence and not pending:
            if language is None:
                language = fence.group(1).lower()
                cwd, activated, copies = ".", False, ()  # every block is a fresh shell
            else:
                language = None
            continue
        if language not in SHELL_LANGUAGES:
            continue
        if not pending:
            start = number
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        logical, pending = pending + line, ""
        words = _shell_words(logical)
        simple: list[list[str]] = [[]]
        for word in words:
            if word in _OPERATORS:
                simple.append([])
            else:
                simple[-1].append(word)
        for argv in (a for a in simple if a):
            command = DocCommand(where=f"{doc}:{start}", text=shlex.join(argv),
                                 argv=tuple(argv), cwd=cwd, activated=activated,
                                 copies=copies)
            found.append(command)
            if is_plain_copy(argv):
                copies += ((argv[1], argv[2]),)
            if argv[0] == "cd" and len(argv) == 2:
                cwd = os.path.normpath(os.path.join(cwd, argv[1]))
            if argv[0] in ("source", ".") and argv[1:] == [".venv/bin/activate"]:
                activated = True
            if argv[0] == "deactivate":
                activated = False
    return found


def doc_commands() -> list[DocCommand]:
    commands: list[DocCommand] = []
    for path in DOCS:
        commands += commands_of_text(path.read_text(encoding="utf-8"),
                                     doc=str(path.relative_to(REPO_ROOT)))
    return commands



def _heading_level(line: str) -> int:
    """1 for ``# x``, 2 for ``## x``, …; 0 for a line that is no heading."""
    hashes = len(line) - len(line.lstrip("#"))
    return hashes if hashes and line[hashes:hashes + 1] == " " else 0


def section_commands(path: Path, heading: str) -> list[DocCommand]:
    """The commands of the fenced blocks under a Markdown heading (``## Your own arm``), up to
    the next heading of the same or a higher level."""
    lines = path.read_text(encoding="utf-8").splitlines()
    level = _heading_level(heading)
    start = lines.index(heading)
    end, in_block = len(lines), False
    for i in range(start + 1, len(lines)):
        if _FENCE.match(lines[i]):
            in_block = not in_block  # a shell comment in a block is no heading
        elif not in_block and 1 <= _heading_level(lines[i]) <= level:
            end = i
            break
    return commands_of_text("\n".join(lines[start:end]) + "\n",
                            doc=str(path.relative_to(REPO_ROOT)), first_line=start + 1)


def copy_source(command: DocCommand, source: str, scratch: Path) -> Path:
    """Where a ``cp`` source is: a file an earlier cp of the block made (in scratch), else
    a path relative to the block's working directory in the repository."""
    if any(dest == source for _, dest in command.copies):
        return scratch / source
    return REPO_ROOT / command.cwd / source


def materialise_copies(command: DocCommand, scratch: Path) -> None:
    """Make in scratch the files the block's earlier ``cp`` commands made (for a command run
    or checked in scratch as its working directory)."""
    for number, (source, dest) in enumerate(command.copies):
        earlier = DocCommand(where=command.where, text="", argv=(), cwd=command.cwd,
                             copies=command.copies[:number])
        target = scratch / dest
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(copy_source(earlier, source, scratch), target)

