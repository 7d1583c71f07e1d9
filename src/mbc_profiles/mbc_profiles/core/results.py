"""A sweep's machine-readable results: per-trial records and `summary.json` (versioned).

Both engines (batch and graph) write the same schema; docs/RESULTS.md describes
it field by field. Records satisfy mbc_daq.core.analysis.TrialLike, so the
reference and reduction ratios come from the one analysis implementation.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbc_daq.core.analysis import reduction_table
from mbc_daq.core.residual_metrics import ResidualMetrics
from mbc_plant.core.modal import in_plane_modes
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import arm_case
from mbc_profiles.core.profiles import M1Params, M2Params, M3Params, TrapezoidParams
from mbc_profiles.core.trial import SweepSettings, TrialRun

SCHEMA_VERSION = 1

STATUS_OK = "ok"
STATUS_INFEASIBLE = "infeasible"
STATUS_FAILED = "failed"


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def metrics_mapping(metrics: ResidualMetrics | None) -> dict[str, float | int | None] | None:
    """A trial's residual metrics as summary.json holds them (None when there are none)."""
    return None if metrics is None else dataclasses.asdict(metrics)


def profile_params(params: M1Params | M2Params | M3Params | TrapezoidParams) -> dict[str, float]:
    """A design's parameters under the names the analysis and reports use."""
    return {k: float(v) for k, v in dataclasses.asdict(params).items()}


@dataclass(frozen=True)
class TrialRecord:
    """One row of results (SI units; None where a figure does not exist)."""

    trial_id: str
    arm: str
    length_mm: int
    family: str
    params: Mapping[str, float]
    status: str
    feasible: bool
    reason: str
    t_a_s: float | None
    t_c_s: float | None
    t_d_s: float | None
    omega_max_radps: float | None
    peak_command_v: float | None
    rms_mps2: float | None
    saturation_count: int
    torque_saturated_ticks: int
    peak_motor_torque_nm: float | None
    peak_gearbox_torque_nm: float | None
    n_samples: int
    bag: str | None = None
    reduction_pct: float | None = None
    comparable: bool = False
    is_reference: bool = False
    note: str = ""
    residual_metrics: Mapping[str, float | int | None] | None = None
    """The fields of mbc_daq.core.residual_metrics.ResidualMetrics (peak, settling time,
    spectrum peak, log-decrement damping of the residual window); None unless ok. Rows
    written before this field existed load without it (None)."""

    @classmethod
    def from_run(cls, run: TrialRun, *, bag: str | None = None) -> TrialRecord:
        design = run.trial.design
        check = run.rig_check
        plant = run.plant
        durations_ok = design.feasible
        return cls(
            trial_id=run.trial.trial_id,
            arm=run.trial.arm_key,
            length_mm=arm_case(run.trial.arm_key).length_mm,
            family=design.family.value,
            params=profile_params(design.params),
            status=STATUS_OK if run.feasible else STATUS_INFEASIBLE,
            feasible=run.feasible,
            reason=check.feasibility.reason,
            t_a_s=design.t_a_s,
            t_c_s=design.t_c_s,
            t_d_s=design.t_d_s,
            omega_max_radps=_finite_or_none(design.omega_max_radps) if durations_ok else None,
            peak_command_v=_finite_or_none(check.peak_command_v),
            rms_mps2=None if run.residual is None else run.residual.rms_mps2,
            saturation_count=run.saturation_count,
            torque_saturated_ticks=0 if plant is None else int(plant.torque_saturated.sum()),
            peak_motor_torque_nm=None if plant is None else float(abs(plant.motor_torque_nm).max()),
            peak_gearbox_torque_nm=(None if plant is None
                                    else float(abs(plant.gearbox_torque_nm).max())),
            n_samples=0 if run.samples is None else len(run.samples),
            bag=bag,
            residual_metrics=metrics_mapping(None if run.residual is None
                                             else run.residual.metrics),
        )

    @classmethod
    def failed(cls, run_trial_id: str, *, arm: str, family: str, params: Mapping[str, float],
               reason: str) -> TrialRecord:
        """A trial that could not be run to the end (the error is the reason)."""
        return cls(trial_id=run_trial_id, arm=arm, length_mm=arm_case(arm).length_mm,
                   family=family, params=dict(params), status=STATUS_FAILED, feasible=True,
                   reason=reason, t_a_s=None, t_c_s=None, t_d_s=None, omega_max_radps=None,
                   peak_command_v=None, rms_mps2=None, saturation_count=0,
                   torque_saturated_ticks=0, peak_motor_torque_nm=None,
                   peak_gearbox_torque_nm=None, n_samples=0)


@dataclass(frozen=True)
class ArmSummary:
    """Per-arm facts every report states."""

    arm: str
    length_mm: int
    theta_m_deg: float
    t_m_s: float
    design_f1_hz: float
    plant_f1_hz: float
    """The plant as run (calibrated unless the sweep said otherwise)."""
    plant_f1_uncalibrated_hz: float
    plant_f1_calibrated_hz: float | None
    stiffness_scale: float
    reference_trial_id: str | None
    reference_rms_mps2: float | None
    reference_candidates: tuple[str, ...]
    reference_note: str = ""
    """Why there is no reference (or what is odd about it); empty when all is well."""


@dataclass(frozen=True)
class SweepSummary:
    """Everything in summary.json."""

    sweep_id: str
    engine: str
    software: Mapping[str, str]
    settings: Mapping[str, Any]
    arms: tuple[ArmSummary, ...]
    trials: tuple[TrialRecord, ...]
    complete: bool = True
    missing_trials: tuple[str, ...] = ()
    schema_version: int = SCHEMA_VERSION
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=False,
                          allow_nan=False) + "\n"

    def trial(self, trial_id: str) -> TrialRecord:
        for record in self.trials:
            if record.trial_id == trial_id:
                return record
        raise KeyError(f"no trial {trial_id!r} in sweep {self.sweep_id}")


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


def summarise(records: Sequence[TrialRecord], *, settings: SweepSettings,
              plants: Mapping[str, PlantModel], design_f1_hz: Mapping[str, float],
              sweep_id: str, engine: str, software: Mapping[str, str],
              missing_trials: Iterable[str] = ()) -> SweepSummary:
    """Attach references and reduction ratios (per arm) and the per-arm facts."""
    report = reduction_table(records)
    by_id = {row.trial_id: row for row in report.rows}
    rows = tuple(dataclasses.replace(r, reduction_pct=by_id[r.trial_id].reduction_pct,
                                     comparable=by_id[r.trial_id].comparable,
                                     is_reference=by_id[r.trial_id].is_reference,
                                     note=by_id[r.trial_id].note)
                 for r in records)
    arms = []
    for arm_key, plant in plants.items():
        arm = arm_case(arm_key)
        ref = report.reference(arm_key) if any(r.arm == arm_key for r in records) else None
        uncalibrated = in_plane_modes(arm.geometry,
                                      joint_stiffness_nm_per_rad=plant.modes.joint_stiffness_nm_per_rad,
                                      n_modes=1, n_elements=plant.n_elements)
        arms.append(ArmSummary(
            arm=arm_key, length_mm=arm.length_mm, theta_m_deg=math.degrees(arm.theta_m_rad),
            t_m_s=arm.t_m_s, design_f1_hz=design_f1_hz[arm_key],
            plant_f1_hz=float(plant.modes.frequencies_hz[0]),
            plant_f1_uncalibrated_hz=float(uncalibrated.frequencies_hz[0]),
            plant_f1_calibrated_hz=(float(plant.modes.frequencies_hz[0])
                                    if plant.calibrated_to_f1_hz is not None else None),
            stiffness_scale=plant.modes.stiffness_scale,
            reference_trial_id=None if ref is None else ref.trial_id,
            reference_rms_mps2=None if ref is None else ref.rms_mps2,
            reference_candidates=() if ref is None else ref.candidate_ids,
            reference_note="" if ref is None else ref.note))
    missing = tuple(missing_trials)
    return SweepSummary(sweep_id=sweep_id, engine=engine, software=dict(software),
                        settings=settings_dict(settings), arms=tuple(arms), trials=rows,
                        complete=not missing, missing_trials=missing)


def write_json_atomic(path: Path, text: str) -> None:
    """Write text to path via a temporary file and rename, so readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp creates 0600; results are for everyone to read
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_summary(path: Path) -> dict[str, Any]:
    """summary.json as plain data; refuses a schema this code does not know."""
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ValueError(f"{path}: schema_version {version!r} is not {SCHEMA_VERSION}; "
                         "re-run the sweep with this version or use a matching mbc-rig")
    return data
