"""The results schema (mbc_daq.core.results) filled from this package's trials.

The schema itself, its codec and summary.json's I/O live in mbc_daq (the lower package, which
the report shares); what only the profile package knows stays here: a design's parameters
(:func:`trapezoid_durations`), a record of a :class:`TrialRun`
(:func:`record_from_run`), the sweep settings as plain values (:func:`settings_dict`) and the
per-arm facts and reductions of a whole sweep (:func:`summarise`, through the one analysis
implementation, mbc_daq.core.analysis), with the "within noise" note of every trial whose
RMS is below twice its arm's sensor floor (the no-motion trial REST, when the sweep ran it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Iterable, Mapping, MutableMapping, Sequence
from typing import Any

from mbc_daq.core.analysis import (
    REST_FAMILY,
    WITHIN_NOISE_FACTOR,
    ReferenceRule,
    TrialReduction,
    reduction_table,
    within_noise,
)
from mbc_daq.core.results import (
    PLANT_VARIANTS_KEY,
    STATUS_INFEASIBLE,
    STATUS_OK,
    ArmSummary,
    SweepSummary,
    TrialRecord,
)
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.table2 import in_plane_f1_hz
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import ProfileDesign
from mbc_profiles.core.trial import SweepSettings, TrialRun


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def trapezoid_durations(profile: MotionProfile) -> tuple[float, float, float] | None:
    """(t_a, t_c, t_d) of a trapezoidal design (the paper's families and TRAP); None for a
    move that has no such durations."""
    if isinstance(profile, ProfileDesign):
        return profile.t_a_s, profile.t_c_s, profile.t_d_s
    return None


def record_from_run(run: TrialRun, *, length_mm: int, bag: str | None = None) -> TrialRecord:
    """The record of a trial as the batch engine ran it (the graph adds its live figures)."""
    trial = run.trial
    profile = trial.profile
    check = run.rig_check
    plant = run.plant
    t_a, t_c, t_d = trapezoid_durations(profile) or (None, None, None)
    return TrialRecord(
        trial_id=trial.trial_id,
        arm=trial.arm_key,
        length_mm=length_mm,
        family=trial.family,
        params=dict(trial.params),
        status=STATUS_OK if run.feasible else STATUS_INFEASIBLE,
        feasible=run.feasible,
        reason=check.feasibility.reason,
        t_a_s=t_a,
        t_c_s=t_c,
        t_d_s=t_d,
        omega_max_radps=(_finite_or_none(profile.omega_max_radps) if profile.feasible
                         else None),
        peak_command_v=_finite_or_none(check.peak_command_v),
        rms_mps2=None if run.residual is None else run.residual.rms_mps2,
        saturation_count=run.saturation_count,
        torque_saturated_ticks=0 if plant is None else int(plant.torque_saturated.sum()),
        peak_motor_torque_nm=None if plant is None else float(abs(plant.motor_torque_nm).max()),
        peak_gearbox_torque_nm=(None if plant is None
                                else float(abs(plant.gearbox_torque_nm).max())),
        n_samples=0 if run.samples is None else len(run.samples),
        bag=bag,
        residual_metrics=None if run.residual is None else run.residual.metrics,
    )


def settings_dict(settings: SweepSettings) -> dict[str, Any]:
    """The sweep settings as plain JSON values (units in the key names)."""
    g = settings.glink
    s = settings.rig.servo
    return {
        "t_r_s": settings.t_r_s,
        "control_rate_hz": settings.rig.control_rate_hz,
        "daq_rate_hz": g.sample_rate_hz,
        "noise_rms_mg": g.noise_rms_mg,
        "noise_seed": g.seed,
        "daq_start_offset_s": g.start_offset_s,
        "daq_clock_drift_ppm": g.clock_drift_ppm,
        "daq_anti_alias_hz": g.anti_alias_hz,
        "daq_range_g": g.range_g,
        "daq_bits": g.bits,
        "filter_cutoff_hz": settings.cutoff_hz,
        "filter_order": settings.filter_order,
        "calibrate_plant": settings.calibrate_plant,
        "plant_f1_hz": dict(settings.plant_f1_hz),
        "n_modes": settings.n_modes,
        "n_elements": settings.n_elements,
        "speed_loop_bandwidth_hz": s.speed_loop_bandwidth_hz,
        "speed_loop_rate_hz": s.speed_loop_rate_hz,
        "vcm_rpm": s.vcm_rpm,
        "gear_ratio": settings.rig.gearbox.ratio,
        "joint_stiffness_nm_per_rad": settings.rig.gearbox.stiffness_nm_per_rad,
    }


def added_reference_note(rule: ReferenceRule) -> str:
    """The note of a reference candidate the sweep ran although its request left it out."""
    params = ", ".join(f"{'ζ' if k == 'zeta' else k} = {v:g}" for k, v in rule.params)
    return ("run as a reference candidate: the requested families or grids leave out the "
            f"reference ({rule.family}, {params})")


def _note(note: str, added: str, noise: str = "") -> str:
    return "; ".join(n for n in (added, note, noise) if n)


def _summary_row(record: TrialRecord, reduction: TrialReduction, *, note: str,
                 rows_seen: MutableMapping[str, tuple[TrialRecord, TrialRecord]] | None,
                 ) -> TrialRecord:
    """The record with its reduction's figures and note (summarise's ``rows_seen``)."""
    seen = None if rows_seen is None else rows_seen.get(record.trial_id)
    if seen is not None and seen[0] is record:
        row = seen[1]
        # repr: 0.0 and -0.0 are equal but differ in summary.json
        if (repr(row.reduction_pct) == repr(reduction.reduction_pct)
                and row.comparable == reduction.comparable
                and row.is_reference == reduction.is_reference and row.note == note):
            return row
    row = dataclasses.replace(record, reduction_pct=reduction.reduction_pct,
                              comparable=reduction.comparable,
                              is_reference=reduction.is_reference, note=note)
    if rows_seen is not None:
        rows_seen[record.trial_id] = (record, row)
    return row


def sensor_floors(records: Iterable[TrialRecord]) -> dict[str, TrialRecord]:
    """Each arm's no-motion trial (family REST) that has an RMS: its sensor floor."""
    return {r.arm: r for r in records if r.family == REST_FAMILY and r.has_rms}


def within_noise_note(record: TrialRecord, floor: TrialRecord | None) -> str:
    """'within noise: …' for a trial whose RMS is below WITHIN_NOISE_FACTOR × its arm's
    floor (SPEC §7: its ranking against another such trial is not something the rig can
    tell), else ''."""
    if floor is None or record.family == REST_FAMILY or not within_noise(record.rms_mps2,
                                                                         floor.rms_mps2):
        return ""
    return (f"within noise: RMS below {WITHIN_NOISE_FACTOR:g} × the sensor floor "
            f"{floor.rms_mps2:.4g} m/s² ({floor.trial_id})")


def summarise(records: Sequence[TrialRecord], *, settings: SweepSettings,
              plants: Mapping[str, PlantModel], arms: Mapping[str, ArmModel],
              tasks: Mapping[str, MoveTask],
              sweep_id: str, engine: str, software: Mapping[str, str],
              missing_trials: Iterable[str] = (), reference: ReferenceRule | None = None,
              arm_rules: Mapping[str, ReferenceRule] | None = None,
              added_reference_ids: Collection[str] = (),
              plant_variants: Mapping[str, Mapping[str, Any]] | None = None,
              rows_seen: MutableMapping[str, tuple[TrialRecord, TrialRecord]] | None = None,
              ) -> SweepSummary:
    """Attach references and reduction ratios (per arm) and the per-arm facts.

    ``reference``: the rule of every arm without one in ``arm_rules`` (default: the
    paper's); ``added_reference_ids``: the reference candidates the sweep ran although its
    request left them out (their note says so); ``plant_variants``: which arms are plant
    variants of which (``extra["plant_variants"]``, written only when there are any).

    ``rows_seen`` (trial id → (record, its row), kept by the caller between summaries of a
    growing sweep, updated here): a row whose record is the same object and whose figures
    are the same as last time is the same row object again, which
    ``mbc_daq.core.results.SummaryEncoder`` then need not encode or even ``repr`` again."""
    report = reduction_table(records, rule=reference, arm_rules=arm_rules)
    rule_of = {r.arm: (arm_rules or {}).get(r.arm, reference or ReferenceRule())
               for r in records}
    by_id = {row.trial_id: row for row in report.rows}
    floors = sensor_floors(records)
    rows = tuple(_summary_row(r, by_id[r.trial_id], note=_note(
        by_id[r.trial_id].note,
        added_reference_note(rule_of[r.arm]) if r.trial_id in added_reference_ids else "",
        within_noise_note(r, floors.get(r.arm))), rows_seen=rows_seen) for r in records)
    summaries = []
    for arm_key, plant in plants.items():
        arm, task = arms[arm_key], tasks[arm_key]
        ref = report.reference(arm_key) if any(r.arm == arm_key for r in records) else None
        uncalibrated_hz = in_plane_f1_hz(arm, k_m=plant.modes.joint_stiffness_nm_per_rad,
                                         n_elements=plant.n_elements)
        summaries.append(ArmSummary(
            arm=arm_key, length_mm=arm.length_mm, theta_m_deg=math.degrees(task.theta_m_rad),
            t_m_s=task.t_m_s, design_f1_hz=task.design_f1_hz,
            plant_f1_hz=float(plant.modes.frequencies_hz[0]),
            plant_f1_uncalibrated_hz=uncalibrated_hz,
            plant_f1_calibrated_hz=(float(plant.modes.frequencies_hz[0])
                                    if plant.calibrated_to_f1_hz is not None else None),
            stiffness_scale=plant.modes.stiffness_scale,
            reference_trial_id=None if ref is None else ref.trial_id,
            reference_rms_mps2=None if ref is None else ref.rms_mps2,
            reference_candidates=() if ref is None else ref.candidate_ids,
            reference_note="" if ref is None else ref.note))
    missing = tuple(missing_trials)
    extra = {PLANT_VARIANTS_KEY: {k: dict(v) for k, v in plant_variants.items()}} \
        if plant_variants else {}
    return SweepSummary(sweep_id=sweep_id, engine=engine, software=dict(software),
                        settings=settings_dict(settings), arms=tuple(summaries), trials=rows,
                        complete=not missing, missing_trials=missing, extra=extra)
