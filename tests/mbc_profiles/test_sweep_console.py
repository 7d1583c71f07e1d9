"""mbc_profiles.sweep.console.resume_command: the exact command that resumes a sweep."""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest

from mbc_profiles.sweep.console import resume_command


@pytest.mark.parametrize(("args", "expected_tail"), [
    ([], ["--ros-args", "-p", "output_dir:=/data/s1"]),
    (["--ros-args", "-p", "arms:=L363"], ["--ros-args", "-p", "output_dir:=/data/s1", "-p",
                                          "arms:=L363"]),
    (["--ros-args", "-p", "jobs:=2", "-p", "output_dir:=rel"],
     ["--ros-args", "-p", "jobs:=2", "-p", "output_dir:=/data/s1"]),
    (["--ros-args", "--params-file", "my sweep.yaml"],
     ["--ros-args", "-p", "output_dir:=/data/s1", "--params-file", "my sweep.yaml"]),
])
def test_the_resume_command_pins_the_output_dir_and_keeps_the_rest(
        args: list[str], expected_tail: list[str]) -> None:
    command = resume_command(args, Path("/data/s1"))
    assert shlex.split(command) == ["ros2", "run", "mbc_profiles", "sweep", *expected_tail]


def test_a_relative_output_dir_is_made_absolute(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    command = resume_command([], Path("bags/20261216-graph"))
    assert command.endswith(f"output_dir:={tmp_path / 'bags' / '20261216-graph'}")
