"""Planning a graph sweep's trials: plain data, no ROS (what the server runs, how it ended).

:class:`TrialJob` is what the profile server (mbc_profiles.server_node) runs and
:class:`TrialOutcome` how a trial ended; both are pickled to and from the worker processes of
a local pool or a Dask cluster (mbc_profiles.sweep.pool, mbc_profiles.sweep.cluster).
:func:`plan_trial` turns a design trial into its :class:`PlannedTrial` (its record so far
and, if feasible, its job), :func:`longest_first` orders a pool's trials, and
:func:`record_of_outcome` and :func:`failed_record` turn the outcome into the results row.
Nothing here imports rclpy, a message package or the orchestration (sweep.graph,
sweep.dispatch, sweep.pool, …), which all import this module.
"""

from __future__ import annotations

import dataclasses
import math
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mbc_daq.core.analysis import ReferenceRule
from mbc_daq.core.results import TrialRecord, metrics_from_mapping
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import Rig
from mbc_plant.rig_reports import TrialResult
from mbc_plant.trial_descriptor import TrialDescriptor
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.records import record_from_run
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trial import SweepSettings, TrialRun, check_trial
from mbc_profiles.trial_msg import build_descriptor

ProgressCallback = Callable[[int, int, Trial], None]

ON_FAILURE_CONTINUE = "continue"
ON_FAILURE_STOP = "stop"
ON_FAILURE_CHOICES = (ON_FAILURE_CONTINUE, ON_FAILURE_STOP)
"""What the sweep does after a failed trial: run the next one, or stop (rest missing)."""


@dataclass(frozen=True)
class TrialJob:
    """One trial for the server: the DoE trial (its design), the rig, t_r and the descriptor."""

    trial: Trial
    rig: Rig
    t_r_s: float
    descriptor: TrialDescriptor


@dataclass(frozen=True)
class TrialOutcome:
    """How a trial ended: ok with the analyzer's result, or failed with the reason."""

    trial_id: str
    ok: bool
    reason: str
    result: TrialResult | None = None
    """The analyzer's result (None when the trial failed before it reported one)."""
    ticks_published: int = 0
    wall_s: float = 0.0


def error_reason(error: BaseException) -> str:
    """A failed trial's reason from an exception: type, message and where it was raised."""
    last = traceback.extract_tb(error.__traceback__)[-1]
    return f"{type(error).__name__}: {error} (at {last.filename}:{last.lineno})"


@dataclasses.dataclass(frozen=True)
class PlannedTrial:
    """One trial of a sweep before it runs: its record so far and, if feasible, its job."""

    index: int
    """Position in the design (the descriptor's trial_index)."""
    trial: Trial
    base: TrialRecord
    """The record without measured fields; the whole record of an infeasible trial."""
    job: TrialJob | None
    """What the server runs; None when the trial is infeasible (nothing to run)."""
    bag_dir: Path
    """Where its bag goes, as the caller gave output_dir (the descriptor has it absolute)."""


def plan_trial(trial: Trial, *, arm: ArmModel, task: TaskDefinition | None, plant: PlantModel,
               settings: SweepSettings, sweep_id: str, trial_index: int, output_dir: Path,
               progress_every: int, reference: ReferenceRule | None = None) -> PlannedTrial:
    """Check a trial's feasibility and, if feasible, build its descriptor and server job
    (``reference``: the arm's reference rule, which the descriptor carries)."""
    rig_check = check_trial(trial, plant=plant, settings=settings)
    base = record_from_run(TrialRun(trial=trial, rig_check=rig_check, command=None,
                                    plant=None, samples=None, residual=None),
                           length_mm=arm.length_mm)
    bag_dir = output_dir / trial.trial_id
    if not rig_check.feasible:
        return PlannedTrial(index=trial_index, trial=trial, base=base, job=None, bag_dir=bag_dir)
    # Absolute for the analyzer (it may run in another process and directory); the record
    # keeps the path as the caller gave it (relative to the sweep's working directory).
    descriptor = build_descriptor(trial, arm=arm, task=task, settings=settings, sweep_id=sweep_id,
                                  trial_index=trial_index, bag_dir=bag_dir.absolute(),
                                  progress_every_ticks=progress_every, reference=reference)
    job = TrialJob(trial=trial, rig=settings.rig, t_r_s=settings.t_r_s, descriptor=descriptor)
    return PlannedTrial(index=trial_index, trial=trial, base=base, job=job, bag_dir=bag_dir)


def longest_first(planned: PlannedTrial) -> tuple[int, int]:
    """Dispatch order of a pool's trials: most ticks first, then design order, so the workers
    stay busy until the end (the short trials fill the gaps)."""
    if planned.job is None:
        raise ValueError(f"trial {planned.trial.trial_id} is infeasible: nothing to dispatch")
    return (-planned.job.descriptor.n_ticks, planned.index)


def record_of_outcome(planned: PlannedTrial, outcome: TrialOutcome) -> TrialRecord:
    """The results row of a trial that ran: the analyzer's figures, or failed with the reason."""
    if not outcome.ok or outcome.result is None:
        return failed_record(planned.trial, outcome.reason, length_mm=planned.base.length_mm)
    return record_from_result(planned.base, outcome.result, bag=str(planned.bag_dir))


def failed_record(trial: Trial, reason: str, *, length_mm: int) -> TrialRecord:
    return TrialRecord.failed(trial.trial_id, arm=trial.arm_key, length_mm=length_mm,
                              family=trial.family,
                              params=trial.params, reason=reason)


def record_from_result(base: TrialRecord, result: TrialResult, *, bag: str) -> TrialRecord:
    """Fill a record's measured fields from the analyzer's /mbc/trial_result.

    Only per-trial values are used: the result's live ``reduction_pct`` and
    ``reference_trial_id`` depend on which trials the analyzer saw before (summarise computes
    the final ones over the whole sweep), so a record never depends on the order trials ran.
    """
    def finite(key: str, value: float | None) -> float:
        if value is None or not math.isfinite(value):
            raise ValueError(f"trial_result {key} = {value!r} is not finite")
        return value

    return dataclasses.replace(
        base, rms_mps2=finite("rms_mps2", result.rms_mps2),
        saturation_count=result.saturation_count,
        torque_saturated_ticks=result.torque_saturated_ticks,
        peak_motor_torque_nm=finite("peak_motor_torque_nm", result.peak_motor_torque_nm),
        peak_gearbox_torque_nm=finite("peak_gearbox_torque_nm", result.peak_gearbox_torque_nm),
        n_samples=result.n_samples, bag=bag,
        residual_metrics=None if result.residual_metrics is None else metrics_from_mapping(
            result.residual_metrics, where="trial_result residual_metrics"))


__all__ = ["ON_FAILURE_CHOICES", "ON_FAILURE_CONTINUE", "ON_FAILURE_STOP", "PlannedTrial",
           "ProgressCallback", "TrialJob", "TrialOutcome", "error_reason", "failed_record",
           "longest_first", "plan_trial", "record_from_result", "record_of_outcome"]
