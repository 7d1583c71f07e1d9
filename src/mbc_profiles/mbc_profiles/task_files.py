"""Task files on disk: the paper's two shipped in ``share/mbc_profiles/tasks/``, or a user's.

The format and its reader are mbc_profiles.core.task; this module finds the shipped files
through the ament index and reads any file by path (docs/ARM_AND_TASK_FILES.md).
"""

from __future__ import annotations

import functools
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

from mbc_profiles.core.task import TaskDefinition, TaskError, task_from_text

TASKS_DIR = "tasks"


def shipped_tasks_dir() -> Path:
    return Path(get_package_share_directory("mbc_profiles")) / TASKS_DIR


def load_task_file(path: str | Path) -> TaskDefinition:
    """Read and validate a task file (TaskError naming the file and the field)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise TaskError(f"task file {path}: cannot be read ({err})") from None
    return task_from_text(text, source=f"task file {path}")


@functools.cache
def paper_tasks() -> dict[str, TaskDefinition]:
    """The shipped tasks (the paper's, one per shipped arm) by arm name."""
    tasks: dict[str, TaskDefinition] = {}
    for path in sorted(shipped_tasks_dir().glob("*.yaml")):
        task = load_task_file(path)
        tasks[task.arm] = task
    if not tasks:
        raise TaskError(f"no task files in {shipped_tasks_dir()}: reinstall mbc_profiles")
    return tasks
