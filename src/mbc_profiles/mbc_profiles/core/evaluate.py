"""Trials on the nominal plant or a perturbed one, through run_trial's chain (SPEC §7).

The comparison (issue 12) runs its designs as :class:`~mbc_profiles.core.doe.Trial` objects
of registered families (mbc_profiles.core.families), through the batch engine's own
:func:`~mbc_profiles.core.trial.plan_trial` / :func:`~mbc_profiles.core.trial.finish_trial`
with the plants stepped side by side (:func:`run_trials`, the same bits as
:func:`~mbc_profiles.core.trial.run_trial` one by one). A trial's noise seed derives from its
id, so a design has the same noise on every plant it is judged on.

The plant a design is judged on can differ from the one it was designed for: the arm's
mode-1 frequency is set through the calibration target (as SweepSettings.plant_f1_hz does,
which scales the bending stiffness, PlantModel.build), and its damping by scaling both
Rayleigh coefficients α, β by one factor, which scales every modal damping ratio
ζ_i = α / (2ω_i) + β ω_i / 2 by that factor. :func:`plant_for` caches the plants (one build
per (arm, f1, damping scale, settings)), :func:`plant_reference_rms` the references: the one
place for both.

:class:`ArmTask` is the arm and its task as the comparison uses them (:func:`arm_task` from
an arm and task definition, the files of issue 11).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from mbc_daq.core.analysis import reduction_pct
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.plant_lockstep import simulate_many
from mbc_plant.core.table2 import in_plane_f1_hz
from mbc_profiles.core.doe import Trial, make_trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trial import SweepSettings, TrialRun, finish_trial, plan_trial


class EvaluationError(ValueError):
    """A plant variant or task asked of the evaluator is outside its range."""


@dataclass(frozen=True)
class ArmTask:
    """The arm and the move every family is compared on."""

    arm: ArmModel
    definition: TaskDefinition
    t_m_s: float
    """The move's time (the task's, or the one a shortest-move search tries)."""
    design_f1_hz: float
    """What the designs are made for (the task's design f1, else the arm model's mode 1)."""
    plant_f1_hz: float
    """The nominal plant's mode 1 (its calibration target; the experiment column)."""

    @property
    def arm_key(self) -> str:
        return self.arm.key

    @property
    def theta_m_rad(self) -> float:
        return self.definition.theta_m_rad

    @property
    def reference_t_m_s(self) -> float:
        """The reference's motion time (SPEC §3: the task's own; kept when t_m is varied, so
        a shorter move is judged against the same reference)."""
        return self.definition.t_m_s

    @property
    def move(self) -> MoveTask:
        return MoveTask(theta_m_rad=self.theta_m_rad, t_m_s=self.t_m_s,
                        design_f1_hz=self.design_f1_hz)

    def with_t_m(self, t_m_s: float) -> ArmTask:
        return dataclasses.replace(self, t_m_s=t_m_s)


def compare_settings(arm: ArmModel, task: TaskDefinition, settings: SweepSettings
                     ) -> SweepSettings:
    """The settings a comparison runs with: the arm's drive on the settings' rig and the
    task's t_r when it gives one (as a sweep of that arm and task does)."""
    out = dataclasses.replace(settings, rig=arm.rig(base=settings.rig))
    if task.t_r_s is not None:
        out = dataclasses.replace(out, t_r_s=task.t_r_s)
    return out


def arm_task(arm: ArmModel, task: TaskDefinition, *, settings: SweepSettings) -> ArmTask:
    """The arm's task with the design f1 resolved and the plant f1 the settings calibrate to."""
    if task.arm != arm.key:
        raise EvaluationError(f"the task moves arm {task.arm!r}, not {arm.key!r}: give the "
                              "task file of this arm")
    design_f1 = task.design_f1_hz
    if design_f1 is None:
        design_f1 = in_plane_f1_hz(arm, k_m=settings.rig.gearbox.stiffness_nm_per_rad,
                                   n_elements=settings.n_elements)
    target = settings.plant_target_hz(arm)
    plant_f1 = target if target is not None else \
        settings.build_plant(arm).modes.frequencies_hz[0]
    return ArmTask(arm=arm, definition=task, t_m_s=task.t_m_s, design_f1_hz=float(design_f1),
                   plant_f1_hz=float(plant_f1))


def _in_range(name: str, value: float, low: float, high: float) -> float:
    if not (math.isfinite(value) and low <= value <= high):
        raise EvaluationError(f"{name} = {value!r} is outside the allowed range "
                              f"[{low:g}, {high:g}]")
    return float(value)


@functools.lru_cache(maxsize=256)
def plant_for(arm: ArmModel, *, settings: SweepSettings, f1_hz: float,
              damping_scale: float = 1.0) -> PlantModel:
    """The arm's plant with mode 1 calibrated to f1_hz and its damping scaled (cached)."""
    _in_range("f1_hz", f1_hz, 0.1, 1000.0)
    _in_range("damping_scale", damping_scale, 0.0, 20.0)
    geometry = arm.geometry
    if damping_scale != 1.0:
        geometry = dataclasses.replace(
            geometry, rayleigh_alpha_per_s=geometry.rayleigh_alpha_per_s * damping_scale,
            rayleigh_beta_s=geometry.rayleigh_beta_s * damping_scale)
    return PlantModel.build(geometry, rig=settings.rig, calibrate_f1_hz=f1_hz,
                            n_modes=settings.n_modes, n_elements=settings.n_elements)


def run_trials(trials: Sequence[Trial], *, plant: PlantModel, settings: SweepSettings
               ) -> list[TrialRun]:
    """run_trial of every trial on one plant, the feasible ones stepped side by side
    (simulate_many: bit for bit as one by one), in the trials' order."""
    plans = [plan_trial(t, plant=plant, settings=settings) for t in trials]
    feasible = [p for p in plans if p.command is not None]
    outputs = iter(simulate_many(plant, [p.command.volts_v for p in feasible
                                         if p.command is not None]))
    return [finish_trial(p, None if p.command is None else next(outputs), settings=settings)
            for p in plans]


def rms_of(run: TrialRun) -> float | None:
    """The run's residual RMS, None when it did not run (infeasible)."""
    return None if run.residual is None else run.residual.rms_mps2


def settling_time_of(run: TrialRun) -> float | None:
    r = run.residual
    return None if r is None or r.metrics is None else r.metrics.settling_time_s


def reason_of(run: TrialRun) -> str:
    return run.rig_check.feasibility.reason


def reference_trials(task: ArmTask) -> list[Trial]:
    """The arm's reference candidates (SPEC §3: M1 at the task's reference r_z, ζ, every r_c
    of its grid) at the task's own t_m, designed for the design f1."""
    d = task.definition
    move = dataclasses.replace(task.move, t_m_s=task.reference_t_m_s)
    return [make_trial(task.arm_key, Family.M1.value,
                       {"r_z": d.reference_r_z, "zeta": d.reference_zeta, "r_c": r_c}, task=move)
            for r_c in d.grid.m1_r_c]


def reference_rms(task: ArmTask, *, plant: PlantModel, settings: SweepSettings) -> float:
    """RMS of the arm's reference on this plant: the larger over its candidates."""
    values: list[float] = []
    for run in run_trials(reference_trials(task), plant=plant, settings=settings):
        rms = rms_of(run)
        if rms is None:
            raise EvaluationError(f"the reference {run.trial.trial_id} of {task.arm_key} is "
                                  f"infeasible: {reason_of(run)}")
        values.append(rms)
    return max(values)


def reduction_percent(rms_mps2: float, reference_mps2: float) -> float:
    """(RMS_ref − RMS) / RMS_ref × 100 % (SPEC §3; mbc_daq.core.analysis.reduction_pct)."""
    return reduction_pct(rms_mps2=rms_mps2, rms_ref_mps2=reference_mps2)


@functools.lru_cache(maxsize=512)
def plant_reference_rms(task: ArmTask, *, settings: SweepSettings, f1_hz: float,
                        damping_scale: float = 1.0) -> float:
    """:func:`reference_rms` on :func:`plant_for`'s plant (cached; depends on the task's
    reference, not on its t_m)."""
    base = task.with_t_m(task.reference_t_m_s)
    if base != task:
        return plant_reference_rms(base, settings=settings, f1_hz=f1_hz,
                                   damping_scale=damping_scale)
    plant = plant_for(task.arm, settings=settings, f1_hz=f1_hz, damping_scale=damping_scale)
    return reference_rms(task, plant=plant, settings=settings)
