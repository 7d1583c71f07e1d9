"""Task files on disk: the paper's two shipped in ``share/mbc_profiles/tasks/``, or a user's.

The format and its reader are mbc_profiles.core.task; this module finds the shipped files
through the ament index and reads any file by path (docs/ARM_AND_TASK_FILES.md).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory

from mbc_plant.core.definition_io import load_yaml_mapping
from mbc_profiles.core.task import TaskDefinition, TaskError, task_from_text

TASKS_DIR = "tasks"


def shipped_tasks_dir() -> Path:
    return Path(get_package_share_directory("mbc_profiles")) / TASKS_DIR


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise TaskError(f"task file {path}: cannot be read ({err})") from None


def load_task_file(path: str | Path) -> TaskDefinition:
    """Read and validate a task file (TaskError naming the file and the field)."""
    return task_from_text(_read(path), source=f"task file {path}")


def read_task_mapping(path: str | Path) -> dict[str, Any]:
    """A task file's fields as written, validated: the base a calibrated task is written
    from (mbc_profiles.calibrate)."""
    load_task_file(path)
    return load_yaml_mapping(_read(path), source=f"task file {path}")


@functools.cache
def shipped_task_files() -> dict[str, Path]:
    """The shipped task files by arm name."""
    files = {load_task_file(path).arm: path
             for path in sorted(shipped_tasks_dir().glob("*.yaml"))}
    if not files:
        raise TaskError(f"no task files in {shipped_tasks_dir()}: reinstall mbc_profiles")
    return files


@functools.cache
def paper_tasks() -> dict[str, TaskDefinition]:
    """The shipped tasks (the paper's, one per shipped arm) by arm name."""
    return {arm: load_task_file(path) for arm, path in shipped_task_files().items()}
