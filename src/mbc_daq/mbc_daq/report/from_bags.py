"""A report's data recomputed from a sweep's bags, and where a report's data came from.

A report reads the results schema (mbc_daq.core.results) directly: the sweep's own
:class:`SweepSummary` in process, or ``summary.json`` through :func:`load_summary`.
:func:`summary_from_bags` builds the same records from an offline analysis of the bags
(:func:`mbc_daq.offline.sweep_analysis.analyze_sweep`), with a :class:`Provenance` saying so.

From bags, every *measured* figure comes from the bags: residual RMS, saturation (the rail
count of the recording), residual metrics, the reference and the reductions (recomputed with
:func:`mbc_daq.core.analysis.reduction_table`, each arm by the reference rule its bags'
descriptors carry), and the design's durations from the trial descriptor. Facts a bag does
not record are taken from the sweep's ``summary.json`` when there is one: the rows of trials
that have no bag (infeasible or failed trials are never run, so they leave no recording),
the peak command and torques, the per-arm plant f1, the software
versions of the run. Without a summary.json these are "not recorded" (None).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mbc_daq.core.analysis import ArmReference, TrialMeasurement, reduction_table
from mbc_daq.core.results import (
    STATUS_FAILED,
    STATUS_OK,
    ArmSummary,
    SweepSummary,
    TrialRecord,
)

if TYPE_CHECKING:  # the bag side imports rclpy; summary-only reports never need it
    from mbc_daq.offline.bag_analysis import BagAnalysis
    from mbc_daq.offline.sweep_analysis import SweepAnalysis
    from mbc_plant.trial_descriptor import TrialDescriptor

SOURCE_SUMMARY = "summary.json"
SOURCE_BAGS = "bags"


@dataclass(frozen=True)
class Provenance:
    """Where a report's data came from: ``source`` (SOURCE_SUMMARY or SOURCE_BAGS) and
    remarks shown under the settings (e.g. what came from summary.json)."""

    source: str = SOURCE_SUMMARY
    notes: tuple[str, ...] = ()


def relative_bag_path(bag: str | os.PathLike[str], *, sweep_dir: str | os.PathLike[str]) -> str:
    """A bag's path relative to the sweep directory (POSIX separators), as summary.json has it.

    Paths outside the sweep directory stay absolute.
    """
    bag_path = Path(bag).resolve()
    base = Path(sweep_dir).resolve()
    try:
        return bag_path.relative_to(base).as_posix()
    except ValueError:
        return bag_path.as_posix()


def _ordered_ids(analyses: Sequence[BagAnalysis], summary: SweepSummary | None) -> list[str]:
    bag_ids = [a.trial_id for a in analyses]
    if summary is None:
        return bag_ids
    order = [t.trial_id for t in summary.trials]
    known = set(order)
    return order + [i for i in bag_ids if i not in known]


def _measurement(record: TrialRecord) -> TrialMeasurement:
    return TrialMeasurement(trial_id=record.trial_id, arm=record.arm, family=record.family,
                            params=dict(record.params), rms_mps2=record.rms_mps2,
                            saturation_count=record.saturation_count)


def _bag_record(a: BagAnalysis, *, prior: TrialRecord | None,
                sweep_dir: str | os.PathLike[str]) -> TrialRecord:
    """A trial's record from its bag; what a bag does not record from the prior row."""
    d = a.descriptor
    assert d is not None
    return TrialRecord(
        trial_id=d.trial_id, arm=d.arm,
        length_mm=prior.length_mm if prior is not None else d.arm_model.length_mm,
        family=d.family, params=dict(d.params), status=STATUS_OK, feasible=True, reason="",
        t_a_s=d.t_a_s, t_c_s=d.t_c_s, t_d_s=d.t_d_s, omega_max_radps=d.omega_max_radps,
        peak_command_v=None if prior is None else prior.peak_command_v,
        rms_mps2=a.rms_mps2, saturation_count=a.rail_count,
        torque_saturated_ticks=None if prior is None else prior.torque_saturated_ticks,
        peak_motor_torque_nm=None if prior is None else prior.peak_motor_torque_nm,
        peak_gearbox_torque_nm=None if prior is None else prior.peak_gearbox_torque_nm,
        n_samples=a.n_samples, bag=relative_bag_path(a.bag, sweep_dir=sweep_dir),
        residual_metrics=a.residual.metrics)


def _unrun_record(old: TrialRecord, analysis: SweepAnalysis) -> TrialRecord:
    """A summary row without a bag: as recorded, or failed if it ran but its bag is gone."""
    if old.status != STATUS_OK:
        return old
    reason = next((p.reason for p in analysis.problems
                   if Path(p.bag).name == Path(old.bag or old.trial_id).name),
                  "no bag of this trial was found")
    return dataclasses.replace(old, status=STATUS_FAILED, reason=f"bag not analysed: {reason}",
                               rms_mps2=None, peak_command_v=None, saturation_count=0,
                               residual_metrics=None)


def summary_from_bags(analysis: SweepAnalysis, *, sweep_dir: str | os.PathLike[str],
                      summary: SweepSummary | None = None
                      ) -> tuple[SweepSummary, Provenance]:
    """The sweep's results recomputed from its bags (see the module doc), and their provenance.

    ``analysis`` is the offline analysis of the sweep; bags without a trial descriptor belong
    to no arm and are left out (the analysis lists them). ``summary`` (the sweep's own,
    optional) supplies the rows of trials without a bag and the facts bags do not record; its
    measured figures are never used for a trial that has a bag.
    """
    described = list(analysis.described)
    by_id = {a.trial_id: a for a in described}
    prior_by_id = {} if summary is None else {t.trial_id: t for t in summary.trials}
    ids = _ordered_ids(described, summary)

    unreduced: list[TrialRecord] = []
    n_unrun = 0
    for trial_id in ids:
        if trial_id in by_id:
            unreduced.append(_bag_record(by_id[trial_id], prior=prior_by_id.get(trial_id),
                                         sweep_dir=sweep_dir))
        else:
            unreduced.append(_unrun_record(prior_by_id[trial_id], analysis))
            n_unrun += 1
    table = reduction_table([_measurement(r) for r in unreduced], arm_rules=analysis.arm_rules)
    reductions = {r.trial_id: r for r in table.rows}
    trials = tuple(dataclasses.replace(
        r, reduction_pct=reductions[r.trial_id].reduction_pct,
        comparable=reductions[r.trial_id].comparable,
        is_reference=reductions[r.trial_id].is_reference, note=reductions[r.trial_id].note)
        for r in unreduced)

    notes = [f"Recomputed from {len(described)} bags under {Path(sweep_dir)}: residual RMS, "
             "saturation (rail count of each recording), references and reductions."]
    if summary is not None:
        notes.append(f"From the sweep's summary.json: {n_unrun} trials without a bag "
                     "(infeasible or failed), per-arm design and plant f1, software versions "
                     "of the run.")
    else:
        notes.append("No summary.json: trials without a bag, the design and plant f1 and the "
                     "run's software versions are not recorded in the bags.")
    if analysis.undescribed:
        notes.append(f"{len(analysis.undescribed)} bags have no trial descriptor and belong "
                     "to no arm: " + ", ".join(Path(a.bag).name for a in analysis.undescribed))
    if analysis.problems:
        notes.append(f"{len(analysis.problems)} bags could not be analysed: "
                     + "; ".join(p.reason for p in analysis.problems))
    settings = dict(summary.settings) if summary is not None else {}
    settings.update(_settings_from_bags(described))
    result = SweepSummary(
        sweep_id=(summary.sweep_id if summary is not None
                  else _sweep_id_from_bags(described, sweep_dir)),
        engine=summary.engine if summary is not None else "unknown",
        software=dict(summary.software) if summary is not None else {},
        settings=settings, arms=_arms_from_bags(described, table.references, summary),
        trials=trials,
        complete=not analysis.problems and (summary is None or summary.complete),
        missing_trials=() if summary is None else summary.missing_trials,
        extra={} if summary is None else dict(summary.extra))
    return result, Provenance(source=SOURCE_BAGS, notes=tuple(notes))


def _distinct(values: Iterable[Any]) -> Any:
    """The single value of a collection, or the sorted list of its distinct values."""
    unique = sorted(set(values))
    return unique[0] if len(unique) == 1 else unique


def _settings_from_bags(analyses: Sequence[BagAnalysis]) -> dict[str, Any]:
    if not analyses:
        return {}
    return {
        "t_r_s": _distinct(a.t_r_s for a in analyses),
        "daq_rate_hz": _distinct(a.sample_rate_hz for a in analyses),
        "filter_cutoff_hz": _distinct(a.cutoff_hz for a in analyses),
        "filter_order": _distinct(a.filter_order for a in analyses),
        "acceleration_topic": _distinct(a.topic for a in analyses),
        "acceleration_axis": _distinct(a.axis for a in analyses),
    }


def _sweep_id_from_bags(analyses: Sequence[BagAnalysis], sweep_dir: str | os.PathLike[str]
                        ) -> str:
    ids = {a.descriptor.sweep_id for a in analyses if a.descriptor is not None}
    if len(ids) == 1:
        return ids.pop()
    return Path(sweep_dir).resolve().name


def _arms_from_bags(analyses: Sequence[BagAnalysis], references: Sequence[ArmReference],
                    prior: SweepSummary | None) -> tuple[ArmSummary, ...]:
    prior_arms = {} if prior is None else {a.arm: a for a in prior.arms}
    t_m = {a.descriptor.arm: a.t_m_s for a in analyses if a.descriptor is not None}
    descriptors: dict[str, TrialDescriptor] = {}
    for a in analyses:
        if a.descriptor is not None:
            descriptors.setdefault(a.descriptor.arm, a.descriptor)
    out: list[ArmSummary] = []
    for ref in references:
        old = prior_arms.get(ref.arm)
        d = descriptors.get(ref.arm)
        theta_rad = None if d is None else d.theta_m_rad
        out.append(ArmSummary(
            arm=ref.arm,
            length_mm=(old.length_mm if old is not None
                       else d.arm_model.length_mm if d is not None else None),
            theta_m_deg=(old.theta_m_deg if old is not None
                         else None if theta_rad is None or not math.isfinite(theta_rad)
                         else math.degrees(theta_rad)),
            t_m_s=t_m.get(ref.arm, None if old is None else old.t_m_s),
            design_f1_hz=(old.design_f1_hz if old is not None
                          else None if d is None else d.design_f1_hz),
            plant_f1_hz=None if old is None else old.plant_f1_hz,
            plant_f1_uncalibrated_hz=None if old is None else old.plant_f1_uncalibrated_hz,
            plant_f1_calibrated_hz=None if old is None else old.plant_f1_calibrated_hz,
            stiffness_scale=None if old is None else old.stiffness_scale,
            reference_trial_id=ref.trial_id, reference_rms_mps2=ref.rms_mps2,
            reference_candidates=tuple(ref.candidate_ids), reference_note=ref.note))
    return tuple(out)


__all__ = ["SOURCE_BAGS", "SOURCE_SUMMARY", "Provenance", "relative_bag_path",
           "summary_from_bags"]
