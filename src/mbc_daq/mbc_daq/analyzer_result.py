"""What the analyzer node publishes once a trial's recording is complete (mbc_daq.analyzer_node).

* :func:`live_residual`: the residual RMS of the first sample topic's bending axis, its stamps
  converted by mbc_plant.sim_time.stamps_to_s from (sec, nanosec) as mbc_daq.offline splits
  them, so ``ros2 run mbc_daq analyze`` computes the same number from the bag, bit for bit;
* :class:`LiveReductions`: the live reduction against the arm's reference among the trials of
  this sweep that this analyzer has seen so far (provisional; summary.json holds the final
  figures, and no record or bag uses it);
* :func:`trial_result`: the ``/mbc/trial_result`` report (mbc_plant.rig_reports.TrialResult)
  from those, the G-Link's final progress and the plant's status.

Plain functions of what the recorder holds: no node, no executor.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mbc_daq.core.analysis import (
    AnalysisError,
    ReferenceRule,
    TrialMeasurement,
    reduction_table,
    residual_rms,
    rule_from_json,
)
from mbc_plant.rig_reports import GLinkProgress, Metrics, PlantStatus, TrialResult
from mbc_plant.sim_time import NS_PER_S, stamps_to_s
from mbc_plant.trial_descriptor import TrialDescriptor


@dataclass(frozen=True, kw_only=True)
class LiveResidual:
    """The residual RMS of a recorded trial, or why there is none."""

    rms_mps2: float | None
    n_window: int
    """Samples in the residual window."""
    metrics: Metrics | None
    error: str = ""
    """'' when computed, else the reason (the trial then fails)."""


def live_residual(descriptor: TrialDescriptor, *, stamps_ns: npt.ArrayLike,
                  values: npt.ArrayLike) -> LiveResidual:
    """mbc_daq.core.analysis.residual_rms of the samples with the descriptor's settings."""
    d = descriptor
    try:
        sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), NS_PER_S)
        residual = residual_rms(stamps_to_s(sec, nanosec), np.asarray(values, dtype=np.float64),
                                t_m_s=d.t_m_s, sample_rate_hz=d.daq_rate_hz, t_r_s=d.t_r_s,
                                cutoff_hz=d.cutoff_hz, order=d.filter_order)
    except AnalysisError as err:
        return LiveResidual(rms_mps2=None, n_window=0, metrics=None,
                            error=f"residual RMS: {err}")
    metrics = None if residual.metrics is None else dataclasses.asdict(residual.metrics)
    return LiveResidual(rms_mps2=residual.rms_mps2, n_window=residual.n_window,
                        metrics=metrics)


class LiveReductions:
    """The trials of the current sweep seen so far, for their live reduction (SPEC §3, via
    mbc_daq.core.analysis.reduction_table). Provisional until every reference candidate has
    run; in the paper's order they are each arm's first trials. A new sweep id starts over.

    A trial's reduction depends only on its own figures and its arm's reference, which
    ``select_reference`` picks among the trials its rule may select
    (``ReferenceRule.may_select``), so the table is made of those and the new trial alone:
    the same figures as the table of every trial so far, at a cost that does not grow with
    the sweep (that table was 0.7 ms a trial at 190 trials)."""

    def __init__(self) -> None:
        self._sweep_id: str | None = None
        self._arms: dict[str, _ArmTrials] = {}

    @staticmethod
    def check(descriptor: TrialDescriptor) -> ReferenceRule:
        """The trial's arm's reference rule (AnalysisError naming the field if it is bad)."""
        return rule_from_json(descriptor.reference_rule,
                              where=f"trial {descriptor.trial_id} reference_rule")

    def add(self, descriptor: TrialDescriptor, *, rms_mps2: float | None,
            saturation_count: int) -> tuple[float | None, str | None]:
        """Record this trial; (its reduction in %, the arm's reference trial id) so far."""
        d = descriptor
        if d.sweep_id != self._sweep_id:
            self._sweep_id = d.sweep_id
            self._arms = {}
        rule = self.check(d)
        arm = self._arms.get(d.arm)
        if arm is None:
            arm = self._arms[d.arm] = _ArmTrials(rule=rule)
        elif arm.rule != rule:  # the arm's latest rule decides, as for the whole table
            arm.rule = rule
            arm.candidates = {k: m for k, m in arm.trials.items() if rule.may_select(m)}
        measurement = TrialMeasurement(
            trial_id=d.trial_id, arm=d.arm, family=d.family, params=dict(d.params),
            rms_mps2=rms_mps2, saturation_count=saturation_count)
        seen = d.trial_id in arm.trials
        arm.trials[d.trial_id] = measurement  # a trial seen again keeps its place
        if not rule.may_select(measurement):
            arm.candidates.pop(d.trial_id, None)
        elif seen and d.trial_id not in arm.candidates:  # a candidate now: at its place
            arm.candidates = {k: m for k, m in arm.trials.items() if rule.may_select(m)}
        else:
            arm.candidates[d.trial_id] = measurement
        items = list(arm.candidates.values())
        if d.trial_id not in arm.candidates:
            items.append(measurement)
        report = reduction_table(items, arm_rules={d.arm: rule})
        row = next(r for r in report.rows if r.trial_id == d.trial_id)
        return row.reduction_pct, report.reference(d.arm).trial_id


@dataclass
class _ArmTrials:
    """One arm's trials of the sweep so far (by id, in order of first arrival), and those of
    them its current rule may select as its reference."""

    rule: ReferenceRule
    trials: dict[str, TrialMeasurement] = dataclasses.field(default_factory=dict)
    candidates: dict[str, TrialMeasurement] = dataclasses.field(default_factory=dict)


def trial_result(descriptor: TrialDescriptor, *, ok: bool, reason: str,
                 residual: LiveResidual, reduction_pct: float | None,
                 reference_trial_id: str | None, final: GLinkProgress, plant: PlantStatus,
                 n_messages: int) -> TrialResult:
    """The /mbc/trial_result report of a trial whose recording is complete."""
    d = descriptor
    return TrialResult(
        trial_id=d.trial_id, sweep_id=d.sweep_id, ok=ok, reason=reason,
        rms_mps2=residual.rms_mps2, residual_metrics=residual.metrics,
        reduction_pct=reduction_pct, reference_trial_id=reference_trial_id,
        n_samples=final.n_samples, n_window=residual.n_window,
        saturation_count=final.saturation_x, saturation_y=final.saturation_y,
        saturation_z=final.saturation_z, bag=str(Path(d.bag_dir)), n_messages=n_messages,
        peak_motor_torque_nm=plant.peak_motor_torque_nm,
        peak_gearbox_torque_nm=plant.peak_gearbox_torque_nm,
        torque_saturated_ticks=plant.torque_saturated_ticks)
