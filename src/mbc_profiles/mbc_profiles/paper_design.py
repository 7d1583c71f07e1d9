"""The paper's design of experiments (SPEC §3) from its shipped arm and task files.

The arms (share/mbc_plant/arms/) and tasks (share/mbc_profiles/tasks/) are read once through
the ament index (mbc_plant.arm_files, mbc_profiles.task_files); the trials are
mbc_profiles.core.doe.grid_trials of each task. The default sweep is :func:`paper_doe`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

from mbc_plant.arm_files import paper_arms
from mbc_profiles.core.doe import DoeError, DoeGrid, Trial, grid_trials
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.task_files import paper_tasks


def paper_task(arm_key: str) -> TaskDefinition:
    """The shipped task of a shipped arm; the error lists them."""
    tasks = paper_tasks()
    if arm_key not in tasks:
        raise DoeError(f"unknown arm {arm_key!r}; the shipped tasks are for "
                       f"{', '.join(tasks)} (or give a task file)")
    return tasks[arm_key]


def paper_grid(arm_key: str) -> DoeGrid:
    """The SPEC §3 grid of an arm (M2 r_n up to 3 for L363, up to 10 for L500)."""
    return paper_task(arm_key).grid


def move_task(task: TaskDefinition, *, design_f1_hz: float | None = None) -> MoveTask:
    """The MoveTask of a task definition (its design f1 unless another is given)."""
    return MoveTask(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                    design_f1_hz=task.design_f1_hz if design_f1_hz is None else design_f1_hz)


def arm_trials(arm_key: str, *, grid: DoeGrid | None = None,
               f1_hz: float | None = None) -> Iterator[Trial]:
    """A shipped arm's trials: M1, M2, M3 of its task (f1_hz: its task's design f1)."""
    task = paper_task(arm_key)
    return grid_trials(arm_key, task=move_task(task, design_f1_hz=f1_hz),
                       grid=grid if grid is not None else task.grid, families=task.families)


def paper_doe(*, arms: Sequence[str] | None = None, grids: Mapping[str, DoeGrid] | None = None,
              f1_hz: Mapping[str, float] | None = None) -> Iterator[Trial]:
    """The default sweep: every shipped arm (in order), M1, M2, M3; ``grids`` and ``f1_hz``
    override an arm's grid / design frequency."""
    keys = tuple(paper_arms()) if arms is None else tuple(arms)
    if not keys:
        raise DoeError("arms is empty: give at least one arm key")
    if len(set(keys)) != len(keys):
        raise DoeError(f"arms {keys!r} repeats an arm: trial ids would clash")
    for mapping_name, mapping in (("grids", grids), ("f1_hz", f1_hz)):
        extra = sorted(set(mapping or {}) - set(keys))
        if extra:
            raise DoeError(f"{mapping_name} names arms not in the sweep: {', '.join(extra)}")
    for key in keys:
        yield from arm_trials(key, grid=(grids or {}).get(key), f1_hz=(f1_hz or {}).get(key))
