"""What a sweep runs: arms, tasks, families, grids and settings, validated once for both engines.

The arms and tasks are definitions (mbc_plant.core.arm_model, mbc_profiles.core.task), by
default the paper's shipped files. One sweep runs on one rig: every arm of a sweep must have
the drive (servo and harmonic drive, joint stiffness) and model size (modes, elements) of the
sweep's settings, which :func:`settings_for_arms` takes from the arms; a request mixing arms
on different drives is refused naming the fields that differ.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from mbc_plant.arm_files import load_arm_file, paper_arms
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.definition_io import differences
from mbc_plant.core.table2 import in_plane_f1_hz
from mbc_profiles.core.doe import DoeGrid, Trial, grid_trials
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.task_files import load_task_file, paper_tasks

SWEEP_FAMILIES = (Family.M1.value, Family.M2.value, Family.M3.value)


class SweepRequestError(ValueError):
    """A sweep request names something that does not exist or is out of range."""


def _paper_arms() -> tuple[ArmModel, ...]:
    return tuple(paper_arms().values())


def _paper_tasks() -> tuple[TaskDefinition, ...]:
    return tuple(paper_tasks().values())


@dataclass(frozen=True)
class SweepRequest:
    """A design of experiments and the settings it runs with."""

    arms: tuple[str, ...] = ()
    """The arms to run, by name; empty: every arm of arm_models, in order."""
    families: tuple[str, ...] = ()
    """The families to run (each arm runs those of its task); empty: every task's."""
    grids: tuple[tuple[str, DoeGrid], ...] = ()
    """Per-arm grid overrides; default: each task's grid."""
    design_f1_hz: tuple[tuple[str, float], ...] = ()
    """Per-arm design-frequency overrides; default: the task's (or the arm model's own f1)."""
    settings: SweepSettings = field(default_factory=SweepSettings)
    arm_models: tuple[ArmModel, ...] = field(default_factory=_paper_arms)
    tasks: tuple[TaskDefinition, ...] = field(default_factory=_paper_tasks)

    def __post_init__(self) -> None:
        known = {a.key: a for a in self.arm_models}
        if len(known) != len(self.arm_models):
            raise SweepRequestError("two arm files have the same name: trial ids would clash")
        if not self.arms:
            object.__setattr__(self, "arms", tuple(known))
        if not self.arms:
            raise SweepRequestError("arms is empty: give at least one arm file")
        for key in self.arms:
            if key not in known:
                raise SweepRequestError(f"arms: unknown arm {key!r}; known: {', '.join(known)}")
        if len(set(self.arms)) != len(self.arms):
            raise SweepRequestError(f"arms {self.arms!r} lists an arm twice")
        task_of = {t.arm: t for t in self.tasks}
        for key in self.arms:
            if key not in task_of:
                raise SweepRequestError(f"arm {key!r} has no task: give a task file whose arm is "
                                        f"{key} (known tasks: {', '.join(task_of) or 'none'})")
        if not self.families:
            object.__setattr__(self, "families", tuple(dict.fromkeys(
                f for key in self.arms for f in task_of[key].families)))
        for fam in self.families:
            if fam not in SWEEP_FAMILIES:
                raise SweepRequestError(f"families: unknown family {fam!r}; known: "
                                        f"{', '.join(SWEEP_FAMILIES)}")
        if len(set(self.families)) != len(self.families):
            raise SweepRequestError(f"families {self.families!r} lists a family twice")
        for key, f1 in self.design_f1_hz:
            if key not in self.arms:
                raise SweepRequestError(f"design_f1_hz names arm {key!r}, not in arms")
            if not (math.isfinite(f1) and f1 > 0.0):
                raise SweepRequestError(f"design_f1_hz[{key}] = {f1!r} must be > 0 Hz")
        for key, _ in self.settings.plant_f1_hz:
            if key not in self.arms:
                raise SweepRequestError(f"plant_f1_hz names arm {key!r}, not in arms")
        for key in self.arms:
            problems = drive_differences(known[key], self.settings)
            if problems:
                raise SweepRequestError(
                    f"arm {key} is not on this sweep's rig (one rig per sweep; run it in a "
                    f"sweep of its own): {'; '.join(problems)}")
        if not self.trials_families_nonempty():
            raise SweepRequestError(
                f"families {', '.join(self.families)}: no selected task runs any of them")

    def trials_families_nonempty(self) -> bool:
        return any(self.arm_families(key) for key in self.arms)

    def arm(self, key: str) -> ArmModel:
        return next(a for a in self.arm_models if a.key == key)

    def task(self, key: str) -> TaskDefinition:
        return next(t for t in self.tasks if t.arm == key)

    def arm_families(self, key: str) -> tuple[str, ...]:
        """The families the arm runs: its task's, in its order, those asked for."""
        return tuple(f for f in self.task(key).families if f in self.families)

    def design_f1(self, arm_key: str) -> float:
        """The design f1: an override, else the task's, else the arm model's own mode 1."""
        override = dict(self.design_f1_hz).get(arm_key)
        if override is not None:
            return override
        task_f1 = self.task(arm_key).design_f1_hz
        if task_f1 is not None:
            return task_f1
        return in_plane_f1_hz(self.arm(arm_key),
                              k_m=self.settings.rig.gearbox.stiffness_nm_per_rad,
                              n_elements=self.settings.n_elements)

    def move_task(self, arm_key: str) -> MoveTask:
        task = self.task(arm_key)
        return MoveTask(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                        design_f1_hz=self.design_f1(arm_key))

    def grid(self, arm_key: str) -> DoeGrid:
        return dict(self.grids).get(arm_key, self.task(arm_key).grid)

    def trials(self) -> list[Trial]:
        """The trials in the sweep's deterministic order (arm, then its task's families)."""
        return [t for key in self.arms
                for t in grid_trials(key, task=self.move_task(key), grid=self.grid(key),
                                     families=self.arm_families(key))]


def drive_differences(arm: ArmModel, settings: SweepSettings) -> list[str]:
    """How an arm's drive and model size differ from the sweep's settings (field paths)."""
    rig = settings.rig
    ours = {"servo": dataclasses.asdict(arm.servo), "gearbox": dataclasses.asdict(arm.gearbox),
            "n_modes": arm.n_modes, "n_elements": arm.n_elements}
    sweep = {"servo": dataclasses.asdict(rig.servo), "gearbox": dataclasses.asdict(rig.gearbox),
             "n_modes": settings.n_modes, "n_elements": settings.n_elements}
    return [d.replace(" there, ", " in the arm file, ").replace(" now", " in the sweep")
            for d in differences(ours, sweep)]


def settings_for_arms(arms: Sequence[ArmModel], *, base: SweepSettings) -> SweepSettings:
    """base on the first arm's drive and model size (the request checks the others match);
    base's output stage and control rate are kept."""
    first = arms[0]
    return dataclasses.replace(base, rig=first.rig(base=base.rig), n_modes=first.n_modes,
                               n_elements=first.n_elements)


def tasks_t_r_s(tasks: Sequence[TaskDefinition], *, default: float) -> float:
    """The sweep's t_r from its tasks: the one they state (they must agree), else default."""
    stated = {t.t_r_s for t in tasks if t.t_r_s is not None}
    if len(stated) > 1:
        raise SweepRequestError(
            "the task files state different t_r_s (" + ", ".join(
                f"{t.arm}: {t.t_r_s:g} s" for t in tasks if t.t_r_s is not None)
            + "); a sweep has one t_r: give -p t_r_s / --t-r")
    return stated.pop() if stated else default


def per_arm(name: str, values: Sequence[float], arms: Sequence[str]
            ) -> tuple[tuple[str, float], ...]:
    """One value per arm of the sweep, in order (or one value for a sweep of one arm)."""
    if not values:
        return ()
    if len(values) != len(arms):
        raise SweepRequestError(f"{name} has {len(values)} value(s) for {len(arms)} arm(s) "
                                f"({', '.join(arms)}): give one per arm, in that order")
    return tuple(zip(arms, (float(v) for v in values), strict=True))


def request_from_files(*, arm_files: Sequence[str] = (), task_files: Sequence[str] = (),
                       arms: Sequence[str] = (), families: Sequence[str] = (),
                       grid_overrides: Mapping[str, tuple[float, ...]] | None = None,
                       design_f1_hz: Sequence[float] = (), plant_f1_hz: Sequence[float] = (),
                       t_r_s: float | None = None,
                       base: SweepSettings | None = None) -> SweepRequest:
    """The request of the sweeps' options (both engines), validated once.

    arm_files: the arms (default: the paper's shipped ones); task_files: their tasks (a
    shipped arm without one keeps its shipped task); arms: which to run (default: all);
    design_f1_hz / plant_f1_hz: one value per arm run (default: the task's design f1, the arm
    file's calibration target); t_r_s: the sweep's t_r (default: the tasks' own, else 3 s);
    base: every other setting (its t_r_s is the fallback).
    """
    settings0 = base if base is not None else SweepSettings()
    models = ([load_arm_file(p) for p in arm_files] if arm_files
              else list(paper_arms().values()))
    own_tasks = [load_task_file(p) for p in task_files]
    shipped = paper_tasks()
    given = {t.arm for t in own_tasks}
    tasks = own_tasks + [shipped[a.key] for a in models
                         if a.key not in given and a.key in shipped]
    chosen = tuple(arms) or tuple(a.key for a in models)
    selected_models = [a for a in models if a.key in chosen] or models
    selected_tasks = [t for t in tasks if t.arm in chosen]
    t_r = t_r_s if t_r_s is not None else tasks_t_r_s(selected_tasks,
                                                        default=settings0.t_r_s)
    settings = settings_for_arms(selected_models, base=dataclasses.replace(
        settings0, t_r_s=t_r, plant_f1_hz=per_arm("plant_f1_hz", plant_f1_hz, chosen)))
    request = SweepRequest(arms=chosen, families=tuple(families), settings=settings,
                           design_f1_hz=per_arm("design_f1_hz", design_f1_hz, chosen),
                           arm_models=tuple(models), tasks=tuple(tasks))
    if grid_overrides:
        request = dataclasses.replace(request, grids=tuple(
            (key, dataclasses.replace(request.grid(key), **grid_overrides)) for key in chosen))
    return request


def parse_list(name: str, text: str | Sequence[str]) -> tuple[str, ...]:
    """A comma-separated (or already split) list parameter, stripped, empty items rejected."""
    items = [text] if isinstance(text, str) else list(text)
    out: list[str] = []
    for item in items:
        for part in item.split(","):
            part = part.strip()
            if not part:
                raise SweepRequestError(f"{name}: empty item in {text!r}")
            out.append(part)
    return tuple(out)
