"""Any motion profile through the batch chain, on the nominal plant or a perturbed one (SPEC §7).

The one place the comparison (issue 12) runs a :class:`~mbc_profiles.core.motion.MotionProfile`:
:func:`evaluate_motion` composes the chain's own pieces, rig check → myRIO command
(:func:`~mbc_profiles.core.command.command_batch`) → plant
(:func:`~mbc_plant.core.plant.simulate`) → G-Link (:func:`~mbc_daq.core.glink.glink_batch`,
the trial's own noise seed from its id) → residual RMS
(:func:`~mbc_daq.core.analysis.residual_rms`), the same calls
:func:`mbc_profiles.core.trial.run_trial` makes for a paper trial. (It exists because
``Trial`` holds a ProfileDesign only; once trials hold any MotionProfile it becomes a call of
run_trial.)

The plant a design is judged on can differ from the one it was designed for: the arm's
mode-1 frequency is set through the calibration target (SweepSettings.plant_f1_hz, which
scales the bending stiffness, PlantModel.build), and its damping by scaling both Rayleigh
coefficients α, β by one factor, which scales every modal damping ratio
ζ_i = α / (2ω_i) + β ω_i / 2 by that factor. :func:`plant_for` caches the plants (one
build per (arm, f1, damping scale, settings)).

The arm and task (θ_m, t_m, design f1, nominal plant f1) come from :func:`arm_task`, the one
function to change when arms and tasks come from files (issue 11).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

from mbc_daq.core.analysis import ResidualRms, reduction_pct, residual_rms
from mbc_daq.core.glink import glink_batch
from mbc_plant.core.plant import PlantModel, simulate
from mbc_plant.core.rig import arm_case
from mbc_profiles.core.command import RigCheck, check_rig_limits, command_batch
from mbc_profiles.core.doe import PAPER_R_C, REFERENCE_R_Z, REFERENCE_ZETA
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import modification_1
from mbc_profiles.core.trial import SweepSettings, trial_glink_config


class EvaluationError(ValueError):
    """A plant variant or task asked of the evaluator is outside its range."""


@dataclass(frozen=True)
class ArmTask:
    """The arm and the move every family is compared on."""

    arm_key: str
    theta_m_rad: float
    t_m_s: float
    design_f1_hz: float
    """What the designs are made for (Table 2 simulation column by default)."""
    plant_f1_hz: float
    """The nominal plant's mode 1 (its calibration target; the experiment column)."""
    reference_t_m_s: float
    """The reference's motion time (SPEC §3: the task's own; kept when t_m is varied, so a
    shorter move is judged against the same reference)."""

    def with_t_m(self, t_m_s: float) -> ArmTask:
        return dataclasses.replace(self, t_m_s=t_m_s)


def arm_task(arm_key: str, *, settings: SweepSettings | None = None) -> ArmTask:
    """The paper's task of an arm (SPEC §3) with the plant f1 the settings calibrate to."""
    arm = arm_case(arm_key)
    s = settings if settings is not None else SweepSettings()
    target = s.plant_target_hz(arm_key)
    plant_f1 = target if target is not None else s.build_plant(arm_key).modes.frequencies_hz[0]
    return ArmTask(arm_key=arm_key, theta_m_rad=arm.theta_m_rad, t_m_s=arm.t_m_s,
                   design_f1_hz=arm.design_f1_hz, plant_f1_hz=float(plant_f1),
                   reference_t_m_s=arm.t_m_s)


def _scale_ok(name: str, value: float, low: float, high: float) -> float:
    if not (math.isfinite(value) and low <= value <= high):
        raise EvaluationError(f"{name} = {value!r} is outside the allowed range "
                              f"[{low:g}, {high:g}]")
    return float(value)


@functools.lru_cache(maxsize=256)
def plant_for(arm_key: str, *, settings: SweepSettings, f1_hz: float,
              damping_scale: float = 1.0) -> PlantModel:
    """The arm's plant with mode 1 calibrated to f1_hz and its damping scaled (cached)."""
    _scale_ok("f1_hz", f1_hz, 0.1, 1000.0)
    _scale_ok("damping_scale", damping_scale, 0.0, 20.0)
    geometry = arm_case(arm_key).geometry
    if damping_scale != 1.0:
        geometry = dataclasses.replace(
            geometry, rayleigh_alpha_per_s=geometry.rayleigh_alpha_per_s * damping_scale,
            rayleigh_beta_s=geometry.rayleigh_beta_s * damping_scale)
    return PlantModel.build(geometry, rig=settings.rig, calibrate_f1_hz=f1_hz,
                            n_modes=settings.n_modes, n_elements=settings.n_elements)


@dataclass(frozen=True)
class Evaluation:
    """One profile on one plant: the rig check and, when feasible, the residual."""

    trial_id: str
    rig_check: RigCheck
    residual: ResidualRms | None
    saturation_count: int = 0
    torque_saturated_ticks: int = 0

    @property
    def feasible(self) -> bool:
        return self.rig_check.feasible

    @property
    def rms_mps2(self) -> float | None:
        return None if self.residual is None else self.residual.rms_mps2

    @property
    def reason(self) -> str:
        return self.rig_check.feasibility.reason

    @property
    def settling_time_s(self) -> float | None:
        r = self.residual
        return None if r is None or r.metrics is None else r.metrics.settling_time_s


def evaluate_motion(profile: MotionProfile, *, trial_id: str, plant: PlantModel,
                    settings: SweepSettings) -> Evaluation:
    """Run a profile through the batch chain (see the module docstring); an infeasible
    profile returns its reasons and no residual, never raises."""
    check = check_rig_limits(profile, j_load_kgm2=plant.modes.joint_inertia_kgm2,
                             rig=settings.rig)
    if not check.feasible:
        return Evaluation(trial_id=trial_id, rig_check=check, residual=None)
    command = command_batch(profile, rig=settings.rig, t_r_s=settings.t_r_s)
    outputs = simulate(plant, command.volts_v)
    config = trial_glink_config(settings, trial_id)
    samples = glink_batch(outputs.sensor_specific_force_mps2, config=config)
    residual = residual_rms(samples.t_true_s, samples.accel_mps2[:, 0], t_m_s=profile.t_m_s,
                            sample_rate_hz=config.sample_rate_hz, t_r_s=settings.t_r_s,
                            cutoff_hz=settings.cutoff_hz, order=settings.filter_order)
    return Evaluation(trial_id=trial_id, rig_check=check, residual=residual,
                      saturation_count=int(samples.saturated[:, 0].sum()),
                      torque_saturated_ticks=int(outputs.torque_saturated.sum()))


def reference_rms(task: ArmTask, *, plant: PlantModel, settings: SweepSettings,
                  tag: str = "") -> float:
    """RMS of the arm's reference (SPEC §3: M1, r_z = 1, ζ = 0.1, the larger over r_c of
    the paper's grid) on this plant, designed for the task's design f1."""
    values: list[float] = []
    for r_c in PAPER_R_C:
        design = modification_1(theta_m_rad=task.theta_m_rad, t_m_s=task.reference_t_m_s,
                                f1_hz=task.design_f1_hz, r_z=REFERENCE_R_Z,
                                zeta=REFERENCE_ZETA, r_c=r_c)
        ev = evaluate_motion(design, trial_id=f"{task.arm_key}-REF-rc{r_c:g}{tag}",
                             plant=plant, settings=settings)
        if ev.rms_mps2 is None:
            raise EvaluationError(f"the reference of {task.arm_key} (M1 r_z = 1, ζ = 0.1, "
                                  f"r_c = {r_c:g}) is infeasible: {ev.reason}")
        values.append(ev.rms_mps2)
    return max(values)


def reduction_percent(rms_mps2: float, reference_mps2: float) -> float:
    """(RMS_ref − RMS) / RMS_ref × 100 % (SPEC §3; mbc_daq.core.analysis.reduction_pct)."""
    return reduction_pct(rms_mps2=rms_mps2, rms_ref_mps2=reference_mps2)


@functools.lru_cache(maxsize=512)
def plant_reference_rms(task: ArmTask, *, settings: SweepSettings, f1_hz: float,
                        damping_scale: float = 1.0) -> float:
    """:func:`reference_rms` on :func:`plant_for`'s plant (cached)."""
    plant = plant_for(task.arm_key, settings=settings, f1_hz=f1_hz, damping_scale=damping_scale)
    return reference_rms(task, plant=plant, settings=settings)
