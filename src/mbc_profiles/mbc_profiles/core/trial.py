"""One trial end to end in batch: profile → myRIO command → plant → G-Link → residual RMS.

These are the very objects the node graph steps tick by tick; running them
here over whole arrays is the fast exploration path and the graph's
cross-check (SPEC §4 decision 1).
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mbc_daq.core.analysis import (
    DEFAULT_RESIDUAL_TIME_S,
    ResidualRms,
    ResidualWindow,
    residual_window,
    window_rms,
    window_rms_columns,
)
from mbc_daq.core.filters import POSTPROCESS_CUTOFF_HZ, POSTPROCESS_ORDER
from mbc_daq.core.glink import GLINK_SAMPLE_RATES_HZ, GLinkConfig, GLinkSamples, glink_batch
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.modal import DEFAULT_N_ELEMENTS, DEFAULT_N_MODES
from mbc_plant.core.plant import PlantModel, PlantOutputs, simulate
from mbc_plant.core.rig import Rig
from mbc_profiles.core.command import CommandBlock, RigCheck, check_rig_limits, command_batch
from mbc_profiles.core.doe import Trial

FloatArray = npt.NDArray[np.float64]


class SweepSettingsError(ValueError):
    """A sweep setting is outside its allowed range."""

SWEEP_SAMPLE_RATES_HZ: tuple[float, ...] = tuple(
    rate for rate in GLINK_SAMPLE_RATES_HZ if rate / 2.0 > POSTPROCESS_CUTOFF_HZ)
"""The G-Link rates a sweep can use: those whose Nyquist frequency lies above the 30 Hz
post-processing cut-off (50 Hz, the G-Link's slowest, cannot carry it)."""


@dataclass(frozen=True)
class SweepSettings:
    """Everything that is the same for every trial of a sweep (reported with its results)."""

    t_r_s: float = DEFAULT_RESIDUAL_TIME_S
    rig: Rig = field(default_factory=Rig)
    glink: GLinkConfig = field(default_factory=GLinkConfig)
    """Its seed is the sweep's noise seed; each trial derives its own from it."""
    calibrate_plant: bool = True
    """Calibrate each arm's mode 1 to plant_f1_hz (default: its arm file's calibration
    target; an arm without one runs first-principles)."""
    plant_f1_hz: tuple[tuple[str, float], ...] = ()
    """Per-arm override of the calibration target, e.g. (("L363", 6.9),)."""
    n_modes: int = DEFAULT_N_MODES
    n_elements: int = DEFAULT_N_ELEMENTS
    cutoff_hz: float = POSTPROCESS_CUTOFF_HZ
    filter_order: int = POSTPROCESS_ORDER

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_r_s) and 0.0 < self.t_r_s <= 60.0):
            raise SweepSettingsError(f"t_r_s = {self.t_r_s!r} is outside the allowed range "
                                     "(0, 60] s")
        if self.glink.control_rate_hz != self.rig.control_rate_hz:
            raise SweepSettingsError(
                f"glink.control_rate_hz = {self.glink.control_rate_hz} must equal the rig's "
                f"control_rate_hz = {self.rig.control_rate_hz} (the G-Link samples the "
                "plant's ticks)")
        nyquist = self.glink.sample_rate_hz / 2.0
        if not (math.isfinite(self.cutoff_hz) and 0.0 < self.cutoff_hz < nyquist):
            raise SweepSettingsError(f"cutoff_hz = {self.cutoff_hz!r} is outside the allowed "
                                     f"range (0, {nyquist:g}) Hz at the G-Link rate")
        if not 1 <= self.filter_order <= 8:
            raise SweepSettingsError(f"filter_order = {self.filter_order!r} is outside [1, 8]")
        for key, f1 in self.plant_f1_hz:
            if not (math.isfinite(f1) and f1 > 0.0):
                raise SweepSettingsError(f"plant_f1_hz[{key}] = {f1!r} must be > 0 Hz")

    def plant_target_hz(self, arm: ArmModel) -> float | None:
        """Mode-1 calibration target of an arm's plant, None when uncalibrated."""
        if not self.calibrate_plant:
            return None
        return dict(self.plant_f1_hz).get(arm.key, arm.calibrate_f1_hz)

    def build_plant(self, arm: ArmModel) -> PlantModel:
        """The arm's plant on this sweep's rig (the request checks the arm's drive is it)."""
        return PlantModel.build(arm.geometry, rig=self.rig,
                                calibrate_f1_hz=self.plant_target_hz(arm),
                                n_modes=self.n_modes, n_elements=self.n_elements)


def trial_seed(sweep_seed: int, trial_id: str) -> int:
    """Noise seed of one trial: depends on the sweep seed and the trial id only, so a
    trial's result does not depend on which other trials run, in what order or where."""
    state = np.random.SeedSequence([sweep_seed, zlib.crc32(trial_id.encode())]).generate_state(1)
    return int(state[0])


def trial_glink_config(settings: SweepSettings, trial_id: str) -> GLinkConfig:
    return dataclasses.replace(settings.glink, seed=trial_seed(settings.glink.seed, trial_id))


@dataclass(frozen=True)
class TrialRun:
    """A finished trial with all its streams (batch) and figures."""

    trial: Trial
    rig_check: RigCheck
    command: CommandBlock | None
    plant: PlantOutputs | None
    samples: GLinkSamples | None
    residual: ResidualRms | None

    @property
    def feasible(self) -> bool:
        return self.rig_check.feasible

    @property
    def saturation_count(self) -> int:
        """G-Link samples clipped at ±10 g on the bending axis."""
        return 0 if self.samples is None else int(np.count_nonzero(self.samples.saturated[:, 0]))


def check_trial(trial: Trial, *, plant: PlantModel, settings: SweepSettings) -> RigCheck:
    """The trial's feasibility on this rig (durations and rig limits)."""
    return check_rig_limits(trial.profile, j_load_kgm2=plant.modes.joint_inertia_kgm2,
                            rig=settings.rig)


class TrialPlanError(ValueError):
    """A trial plan was finished with plant outputs that are not its command's."""


@dataclass(frozen=True)
class TrialPlan:
    """A trial checked against the rig and, when feasible, its command: what the plant is fed.

    The batch engine plans every trial of an arm, steps their plants side by side
    (simulate_many), then finishes each (finish_trial); run_trial does the three for one.
    """

    trial: Trial
    rig_check: RigCheck
    command: CommandBlock | None
    """None when the trial is infeasible."""


def plan_trial(trial: Trial, *, plant: PlantModel, settings: SweepSettings) -> TrialPlan:
    """The trial's rig check and, when feasible, its myRIO command."""
    rig_check = check_trial(trial, plant=plant, settings=settings)
    command = (command_batch(trial.profile, rig=settings.rig, t_r_s=settings.t_r_s)
               if rig_check.feasible else None)
    return TrialPlan(trial=trial, rig_check=rig_check, command=command)


def finish_trial(plan: TrialPlan, outputs: PlantOutputs | None, *,
                 settings: SweepSettings) -> TrialRun:
    """The trial from its plant's outputs for plan.command: G-Link samples and residual RMS.
    An infeasible plan (no command, outputs None) returns its reason and no streams."""
    command = plan.command
    if command is None or outputs is None:
        if command is not None or outputs is not None:
            raise TrialPlanError(f"trial {plan.trial.trial_id}: plant outputs are given exactly "
                                 "when the plan has a command (a feasible trial)")
        return TrialRun(trial=plan.trial, rig_check=plan.rig_check, command=None, plant=None,
                        samples=None, residual=None)
    if len(outputs) != len(command):
        raise TrialPlanError(f"trial {plan.trial.trial_id}: {len(outputs)} ticks of plant "
                             f"outputs for a command of {len(command)} ticks")
    samples, residual = measure_residual(plan.trial.trial_id,
                                         outputs.sensor_specific_force_mps2,
                                         t_m_s=plan.trial.profile.t_m_s, settings=settings)
    return TrialRun(trial=plan.trial, rig_check=plan.rig_check, command=command, plant=outputs,
                    samples=samples, residual=residual)


def _window(t_s: npt.ArrayLike, accel_x: npt.ArrayLike, *, t_m_s: float,
            settings: SweepSettings) -> ResidualWindow:
    return residual_window(t_s, accel_x, t_m_s=t_m_s, sample_rate_hz=settings.glink.sample_rate_hz,
                           t_r_s=settings.t_r_s, cutoff_hz=settings.cutoff_hz,
                           order=settings.filter_order)


def measure_residual(trial_id: str, specific_force_mps2: npt.ArrayLike, *, t_m_s: float,
                     settings: SweepSettings) -> tuple[GLinkSamples, ResidualRms]:
    """The trial's G-Link samples of the sensor's specific force (n_ticks × 3, from tick 0)
    and their residual RMS over [t_m, t_m + t_r): what a trial's plant outputs become."""
    samples = glink_batch(specific_force_mps2, config=trial_glink_config(settings, trial_id))
    window = _window(samples.t_true_s, samples.accel_mps2[:, 0], t_m_s=t_m_s, settings=settings)
    return samples, window_rms(window)


def residual_rms_of_trials(trial_ids: Sequence[str], specific_force_x_mps2: FloatArray, *,
                           t_m_s: float, settings: SweepSettings) -> FloatArray:
    """measure_residual's RMS for k trials of one length at once: their bending specific
    force (k × n_ticks; the other axes do not enter the bending reading), each through its
    own G-Link, then all filtered and windowed together (the same numbers)."""
    force = np.zeros((specific_force_x_mps2.shape[1], 3))
    readings = []
    t_s = None
    for trial_id, fx in zip(trial_ids, specific_force_x_mps2, strict=True):
        force[:, 0] = fx
        samples = glink_batch(force, config=trial_glink_config(settings, trial_id))
        readings.append(samples.accel_mps2[:, 0])
        t_s = samples.t_true_s
    if t_s is None:
        return np.zeros(0)
    return window_rms_columns(_window(t_s, np.column_stack(readings), t_m_s=t_m_s,
                                      settings=settings))


def run_trial(trial: Trial, *, plant: PlantModel, settings: SweepSettings) -> TrialRun:
    """Run one trial in batch; an infeasible trial returns its reason and no streams."""
    plan = plan_trial(trial, plant=plant, settings=settings)
    outputs = None if plan.command is None else simulate(plant, plan.command.volts_v)
    return finish_trial(plan, outputs, settings=settings)
