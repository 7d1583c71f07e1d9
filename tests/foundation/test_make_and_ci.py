"""The README's two commands, the Makefile behind them and .ci/run agree and fail properly."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from tests.foundation._support import REPO_ROOT


def _readme_setup_commands() -> list[str]:
    """Shell commands of the first code block of README.md (the fresh-machine set-up)."""
    text = (REPO_ROOT / "README.md").read_text()
    block = re.search(r"```(?:bash|sh)?\n(.*?)```", text, flags=re.S)
    assert block is not None, "README.md has no code block"
    return [line.split("#", 1)[0].strip() for line in block.group(1).splitlines()
            if line.split("#", 1)[0].strip()]


def test_readme_starts_with_the_two_commands() -> None:
    text = (REPO_ROOT / "README.md").read_text()
    first_block_at = text.index("```")
    assert text.count("\n## ", 0, first_block_at) == 0  # nothing comes before them
    assert _readme_setup_commands() == ["make sweep", "make test"]


def test_ci_runs_exactly_the_readme_test_command() -> None:
    ci = REPO_ROOT / ".ci" / "run"
    assert os.access(ci, os.X_OK)
    lines = [line.strip() for line in ci.read_text().splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    assert lines[0] == "set -euo pipefail"
    command = lines[-1].removeprefix("exec ").removesuffix(" </dev/null")
    assert command == _readme_setup_commands()[1] == "make test"


def test_make_test_runs_ruff_mypy_and_pytest() -> None:
    dry = subprocess.run(["make", "-n", "--no-print-directory", "lint", "typecheck", "pytest"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
                         check=False)
    assert dry.returncode == 0, dry.stderr
    commands = dry.stdout
    assert re.search(r"bin/ruff check .*\bsrc\b.*\btests\b.*\btools\b", commands)
    assert re.search(r"bin/mypy .*src/mbc_plant/mbc_plant", commands)
    assert re.search(r"bin/python -m pytest", commands)
    dependencies = subprocess.run(["make", "-p", "-n", "help"], cwd=REPO_ROOT,
                                  capture_output=True, text=True, timeout=120, check=False)
    assert re.search(r"^test: lint typecheck pytest$", dependencies.stdout, flags=re.M)


@pytest.mark.slow
def test_no_tests_collected_fails_make(tmp_path: Path) -> None:
    # pytest exits 5 when it collects nothing; the test command must not pass on that.
    (tmp_path / "test_nothing_here.py").write_text("# no tests\n")
    result = subprocess.run(["make", "--no-print-directory", "pytest",
                             f"PYTEST_ARGS=-p no:cacheprovider {tmp_path}"],
                            cwd=REPO_ROOT, capture_output=True, text=True, timeout=300,
                            check=False)
    assert result.returncode != 0
    assert "no tests ran" in result.stdout
    assert "Error 5" in result.stderr
