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
from typing import Any

from mbc_daq.core.analysis import REST_FAMILY, ReferenceRule, TrialMeasurement
from mbc_plant.arm_files import load_arm_file, paper_arms
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.definition_io import differences
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.plant_variant import PlantVariant, PlantVariantError, variant_arm
from mbc_plant.core.table2 import in_plane_f1_hz
from mbc_profiles.core.doe import (
    GRID_FAMILIES,
    SHAPER_FAMILIES,
    SMOOTH_FAMILIES,
    DoeGrid,
    Trial,
    grid_trials,
    make_defined_trial,
    reference_candidate_ids,
)
from mbc_profiles.core.families import MoveTask, family_spec
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trajectory import TrajectorySamples
from mbc_profiles.core.trial import SweepSettings, check_trial
from mbc_profiles.task_files import load_task_file, paper_tasks

SWEEP_FAMILIES = (Family.M1.value, Family.M2.value, Family.M3.value)
"""The paper's families (its tasks run these)."""
TRAJECTORY_FAMILY = Family.TRAJECTORY.value
EXTRA_FAMILIES = (Family.TRAPEZOID.value, *SHAPER_FAMILIES, *SMOOTH_FAMILIES, REST_FAMILY,
                  TRAJECTORY_FAMILY)
"""Families a sweep runs when asked for even where a task does not list them (TRAP, the
shapers, SCURVE, POLY and CYCLOIDAL over the grid's values, default or the task's;
trajectory: the request's trajectory)."""
KNOWN_FAMILIES = (*SWEEP_FAMILIES, *EXTRA_FAMILIES)
FLOOR_FAMILIES = (*SHAPER_FAMILIES, *SMOOTH_FAMILIES)
"""Families that reach the sensor floor (SPEC §7: 99.9 % reductions, ≈ 0.005 m/s²): a sweep
running any of them runs the no-motion trial REST on each arm too, so its report states the
floor beside the ranking and flags the trials within noise."""
REFERENCE_AUTO = "auto"
"""The paper's reference (M1, r_z = 1, ζ = 0.1, the larger RMS over r_c), run even when the
request's families or grids leave it out."""
REFERENCE_NONE = "none"
"""No reference: no reductions; the tables rank the trials by RMS."""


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
    reference: tuple[str, ...] = (REFERENCE_AUTO,)
    """``auto``, ``none``, or trial ids of the sweep, at most one per arm (the other arms
    keep the paper's rule, without adding its trials)."""
    trajectory: TrajectorySamples | None = None
    """The samples of the ``trajectory`` family (given exactly when it is in families)."""
    designs: tuple[Trial, ...] = ()
    """Trials run as given, after their arm's grid trials: designs of any registered family
    made elsewhere (the comparison's optimised and shaped designs), each of an arm of the
    request, on its task's move."""
    plant_variants: tuple[tuple[str, str, PlantVariant], ...] = ()
    """(variant arm, its nominal arm, the scales) of every plant variant among ``arms``
    (:func:`with_plant_variants`): the same designs on a plant of scaled f1 / damping."""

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
            if fam not in KNOWN_FAMILIES:
                raise SweepRequestError(f"families: unknown family {fam!r}; known: "
                                        f"{', '.join(KNOWN_FAMILIES)}")
        if len(set(self.families)) != len(self.families):
            raise SweepRequestError(f"families {self.families!r} lists a family twice")
        if REST_FAMILY not in self.families and any(f in FLOOR_FAMILIES
                                                    for f in self.families):
            object.__setattr__(self, "families", (*self.families, REST_FAMILY))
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
        self._check_designs()
        self._check_trajectory()
        self._check_reference()

    def trials_families_nonempty(self) -> bool:
        return any(self.arm_families(key) for key in self.arms) or (
            TRAJECTORY_FAMILY in self.families) or bool(self.designs)

    def _check_designs(self) -> None:
        ids = [t.trial_id for t in self.designs]
        if len(set(ids)) != len(ids):
            raise SweepRequestError("designs lists a trial twice")
        for trial in self.designs:
            if trial.arm_key not in self.arms:
                raise SweepRequestError(f"design {trial.trial_id} is of arm {trial.arm_key}, "
                                        f"not one of arms {', '.join(self.arms)}")
            task = self.move_task(trial.arm_key)
            if (trial.task.theta_m_rad, trial.task.t_m_s) != (task.theta_m_rad, task.t_m_s):
                raise SweepRequestError(f"design {trial.trial_id} is not of its arm's task "
                                        f"(θ_m, t_m = {task.theta_m_rad:g} rad, "
                                        f"{task.t_m_s:g} s)")

    def _check_trajectory(self) -> None:
        wanted = TRAJECTORY_FAMILY in self.families
        if wanted and self.trajectory is None:
            raise SweepRequestError("families names trajectory but no trajectory is given; "
                                    "give the trajectory file (sweep_batch --trajectory FILE; "
                                    "sweep, server: -p trajectory:=FILE)")
        if not wanted and self.trajectory is not None:
            raise SweepRequestError(f"a trajectory ({self.trajectory.source}) is given but "
                                    "families does not name trajectory; add it to families")
        reasons = [f"{t.arm_key}: {r}" for t in self._trajectory_trials()
                   for r in t.profile.feasibility.reasons]
        if reasons:
            raise SweepRequestError("the trajectory cannot run: " + "; ".join(reasons))

    def _trajectory_trials(self) -> list[Trial]:
        """One trial per arm: the trajectory as that arm's move (its task's θ_m, t_m)."""
        if self.trajectory is None:
            return []
        definition = self.trajectory.to_dict()
        return [make_defined_trial(key, TRAJECTORY_FAMILY, definition, task=self.move_task(key),
                                   control_rate_hz=self.settings.rig.control_rate_hz)
                for key in self.arms]

    def check_rig_limits(self, plants: Mapping[str, PlantModel]) -> None:
        """Refuse (SweepRequestError, every reason) a trajectory the rig cannot follow: the
        command range and the torque limits of each arm's plant. A family's grid points are
        reported infeasible, never refused; the one given file is refused."""
        reasons: list[str] = []
        for trial in self._trajectory_trials():
            check = check_trial(trial, plant=plants[trial.arm_key], settings=self.settings)
            reasons.extend(f"{trial.arm_key}: {r}" for r in check.feasibility.reasons)
        if reasons and self.trajectory is not None:
            raise SweepRequestError(f"the trajectory {self.trajectory.source} cannot run on "
                                    "the rig: " + "; ".join(reasons))

    def _check_reference(self) -> None:
        ref = self.reference
        if not ref:
            raise SweepRequestError("reference is empty; give auto, none or trial ids")
        if ref in ((REFERENCE_AUTO,), (REFERENCE_NONE,)):
            return
        if REFERENCE_AUTO in ref or REFERENCE_NONE in ref:
            raise SweepRequestError(f"reference {', '.join(ref)}: auto and none stand alone; "
                                    "give one of them, or trial ids")
        trials = {t.trial_id: t.arm_key for t in self._requested_trials()}
        seen: dict[str, str] = {}
        for trial_id in ref:
            if trial_id not in trials:
                raise SweepRequestError(
                    f"reference {trial_id!r} is not a trial of this sweep; name one of its "
                    "trials (e.g. " + ", ".join(list(trials)[:3]) + "), auto or none")
            arm = trials[trial_id]
            if arm in seen:
                raise SweepRequestError(f"reference names two trials of arm {arm}: "
                                        f"{seen[arm]}, {trial_id}; give one per arm")
            seen[arm] = trial_id

    def task_reference_rule(self, key: str) -> ReferenceRule:
        """The arm's task file's rule: M1 at its reference r_z, ζ (SPEC §3 by default)."""
        task = self.task(key)
        return ReferenceRule(family=Family.M1.value,
                             params=(("r_z", task.reference_r_z), ("zeta", task.reference_zeta)))

    def reference_rules(self) -> dict[str, ReferenceRule]:
        """The rule each arm's reference is picked by (the analysis's ``arm_rules``, and what
        each trial's descriptor carries): ``none`` → none; a trial named for the arm → that
        trial alone; otherwise the arm's task file's rule."""
        rules: dict[str, ReferenceRule] = {}
        named = {} if self.reference in ((REFERENCE_AUTO,), (REFERENCE_NONE,)) else {
            t.arm_key: t.trial_id for t in self._requested_trials()
            if t.trial_id in self.reference}
        for key in self.arms:
            task_rule = self.task_reference_rule(key)
            if self.reference == (REFERENCE_NONE,):
                rules[key] = dataclasses.replace(task_rule, enabled=False)
            elif key in named:
                rules[key] = dataclasses.replace(task_rule, named=(named[key],),
                                                 strict_named=True)
            else:
                rules[key] = task_rule
        return rules

    def arm(self, key: str) -> ArmModel:
        return next(a for a in self.arm_models if a.key == key)

    def task(self, key: str) -> TaskDefinition:
        return next(t for t in self.tasks if t.arm == key)

    def arm_families(self, key: str) -> tuple[str, ...]:
        """The grid families the arm runs: its task's, in its order, those asked for; then
        TRAP when asked for and the task does not list it."""
        listed = self.task(key).families
        return (tuple(f for f in listed if f in self.families)
                + tuple(f for f in self.families
                        if f in EXTRA_FAMILIES and f in GRID_FAMILIES and f not in listed))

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

    def _requested_trials(self) -> list[Trial]:
        trajectories = {t.arm_key: t for t in self._trajectory_trials()}
        return [t for key in self.arms
                for t in [*grid_trials(key, task=self.move_task(key), grid=self.grid(key),
                                       families=self.arm_families(key)),
                          *(d for d in self.designs if d.arm_key == key),
                          *([trajectories[key]] if key in trajectories else [])]]

    def _reference_trials(self, key: str) -> list[Trial]:
        """The arm's reference candidates (its task's rule: M1 at r_z, ζ) for every r_c of
        its M1 grid; the analysis takes the larger RMS."""
        task = self.task(key)
        grid = dataclasses.replace(self.grid(key), m1_r_z=(task.reference_r_z,),
                                   m1_zeta=(task.reference_zeta,))
        ids = set(reference_candidate_ids(key, grid=grid, r_z=task.reference_r_z,
                                          zeta=task.reference_zeta))
        return [t for t in grid_trials(key, task=self.move_task(key), grid=grid,
                                       families=(Family.M1.value,)) if t.trial_id in ids]

    def added_reference_ids(self) -> tuple[str, ...]:
        """Ids of the reference candidates run although the request leaves them out
        (``reference`` auto, for each arm with none of them among its trials)."""
        if self.reference != (REFERENCE_AUTO,):
            return ()
        requested = self._requested_trials()
        added: list[str] = []
        for key in self.arms:
            rule = self.task_reference_rule(key)
            if not any(t.arm_key == key and rule.matches(_measured(t)) for t in requested):
                added.extend(t.trial_id for t in self._reference_trials(key))
        return tuple(added)

    def trials(self) -> list[Trial]:
        """The trials in the sweep's deterministic order: per arm, its added reference
        candidates (:meth:`added_reference_ids`), its task's families, then its trajectory."""
        requested = self._requested_trials()
        added = set(self.added_reference_ids())
        out: list[Trial] = []
        for key in self.arms:
            out.extend(t for t in self._reference_trials(key) if t.trial_id in added)
            out.extend(t for t in requested if t.arm_key == key)
        return out


def plant_variants_extra(request: SweepRequest) -> dict[str, dict[str, Any]]:
    """summary.json ``extra["plant_variants"]``: variant arm → {arm, f1_scale,
    damping_scale} (empty without variants; the report's mismatch map reads it)."""
    return {key: {"arm": base, "f1_scale": v.f1_scale, "damping_scale": v.damping_scale}
            for key, base, v in request.plant_variants}


def with_plant_variants(request: SweepRequest, *, f1_scales: Sequence[float] = (1.0,),
                        damping_scales: Sequence[float] = (1.0,)) -> SweepRequest:
    """The request with every arm also run on its plant variants (SPEC §7 robustness): for
    each f1 scale × damping scale but (1, 1), the variant arm (mbc_plant.core.plant_variant:
    mode 1 = the nominal plant's × f1 scale, damping × its scale) with the arm's task, grid,
    designs and design f1 (held fixed), right after the arm. The nominal arm always runs."""
    for name, values in (("plant_f1_scales", f1_scales),
                         ("plant_damping_scales", damping_scales)):
        if not values:
            raise SweepRequestError(f"{name} is empty: give at least one scale (1 = nominal)")
        texts = [f"{v:.6g}" for v in values]
        if len(set(texts)) != len(texts):
            raise SweepRequestError(f"{name} {list(values)!r} repeats a scale")
    try:
        variants = [PlantVariant(f1_scale=float(f), damping_scale=float(d))
                    for f in f1_scales for d in damping_scales]
    except PlantVariantError as err:
        raise SweepRequestError(f"plant_f1_scales / plant_damping_scales: {err}") from None
    variants = [v for v in variants if not v.nominal]
    if not variants:
        return request
    settings = request.settings
    if not settings.calibrate_plant and any(v.f1_scale != 1.0 for v in variants):
        raise SweepRequestError("plant_f1_scales other than 1 need calibrate_plant true (the "
                                "scaled f1 is the plant's calibration target)")
    arms: list[str] = []
    models = list(request.arm_models)
    tasks = list(request.tasks)
    grids = dict(request.grids)
    designs = list(request.designs)
    added: list[tuple[str, str, PlantVariant]] = []
    for key in request.arms:
        arm = request.arm(key)
        target = settings.plant_target_hz(arm)
        nominal_f1 = target if target is not None else float(
            settings.build_plant(arm).modes.frequencies_hz[0])
        arms.append(key)
        for v in variants:
            try:
                model = variant_arm(arm, v, nominal_f1_hz=nominal_f1)
            except PlantVariantError as err:
                raise SweepRequestError(str(err)) from None
            arms.append(model.key)
            models.append(model)
            tasks.append(dataclasses.replace(request.task(key), arm=model.key,
                                              design_f1_hz=request.design_f1(key)))
            if key in grids:
                grids[model.key] = grids[key]
            designs.extend(dataclasses.replace(d, arm_key=model.key,
                                               trial_id=model.key + d.trial_id[len(key):])
                           for d in request.designs if d.arm_key == key)
            added.append((model.key, key, v))
    return dataclasses.replace(request, arms=tuple(arms), arm_models=tuple(models),
                               tasks=tuple(tasks), grids=tuple(grids.items()),
                               designs=tuple(designs), plant_variants=tuple(added))


def trajectory_trial_id(arm_key: str, samples: TrajectorySamples) -> str:
    """``<arm>-trajectory-<first 10 hex digits of the samples' SHA-256>``: a changed file is
    another trial (resume runs it again). The registry's id (mbc_profiles.core.families)."""
    defined = family_spec(TRAJECTORY_FAMILY).defined
    assert defined is not None  # registered as a family defined by data
    return f"{arm_key}-{TRAJECTORY_FAMILY}-{defined.id_suffix(samples.to_dict())}"


def _measured(trial: Trial) -> TrialMeasurement:
    """A trial as the analysis sees it (family and parameters), to test the reference rule."""
    return TrialMeasurement(trial_id=trial.trial_id, arm=trial.arm_key, family=trial.family,
                            params=trial.params)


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
                       base: SweepSettings | None = None,
                       reference: Sequence[str] = (REFERENCE_AUTO,),
                       trajectory: TrajectorySamples | None = None,
                       plant_f1_scales: Sequence[float] = (1.0,),
                       plant_damping_scales: Sequence[float] = (1.0,)) -> SweepRequest:
    """The request of the sweeps' options (both engines), validated once.

    arm_files: the arms (default: the paper's shipped ones); task_files: their tasks (a
    shipped arm without one keeps its shipped task); arms: which to run (default: all);
    design_f1_hz / plant_f1_hz: one value per arm run (default: the task's design f1, the arm
    file's calibration target); t_r_s: the sweep's t_r (default: the tasks' own, else 3 s);
    base: every other setting (its t_r_s is the fallback); reference: auto, none or trial
    ids; trajectory: the trajectory family's samples; plant_f1_scales / plant_damping_scales:
    the plant variants every arm also runs on (:func:`with_plant_variants`).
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
                           arm_models=tuple(models), tasks=tuple(tasks),
                           reference=tuple(reference), trajectory=trajectory)
    if grid_overrides:
        request = dataclasses.replace(request, grids=tuple(
            (key, dataclasses.replace(request.grid(key), **grid_overrides)) for key in chosen))
    return with_plant_variants(request, f1_scales=plant_f1_scales,
                               damping_scales=plant_damping_scales)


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
