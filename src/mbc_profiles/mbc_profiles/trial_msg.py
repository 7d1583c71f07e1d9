"""A DoE trial and its sweep settings as the graph's trial descriptor (mbc_plant codec).

The descriptor carries exactly what the batch engine (mbc_profiles.core.trial.run_trial) uses,
so each node rebuilds the same objects: the plant from the arm, rig and calibration target
(SweepSettings.build_plant), the G-Link from trial_glink_config (the trial's own noise seed),
the analysis from t_m, t_r, the DAQ rate and the filter settings, the reductions from the
arm's reference rule; and :func:`trial_from_descriptor` rebuilds the trial itself (its move,
through the family registry: a family of parameters from ``params``, a trajectory from
``profile_definition``), which is what the server commands.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from mbc_daq.core.analysis import ReferenceRule, rule_to_mapping
from mbc_plant.core.arm_model import ArmModel, arm_to_json
from mbc_plant.trial_descriptor import DescriptorError, TrialDescriptor
from mbc_profiles.core.command import trial_tick_count
from mbc_profiles.core.doe import Trial, rebuild_trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.records import trapezoid_durations
from mbc_profiles.core.task import TaskDefinition, task_to_mapping
from mbc_profiles.core.trial import SweepSettings, trial_glink_config


def build_descriptor(trial: Trial, *, arm: ArmModel, task: TaskDefinition | None,
                     settings: SweepSettings, sweep_id: str,
                     trial_index: int, bag_dir: Path,
                     progress_every_ticks: int,
                     reference: ReferenceRule | None = None) -> TrialDescriptor:
    """The descriptor of one feasible trial (its durations must be feasible); ``reference``:
    its arm's reference rule (None: not stated, the paper's)."""
    profile = trial.profile
    t_a, t_c, t_d = trapezoid_durations(profile) or (None, None, None)
    config = trial_glink_config(settings, trial.trial_id)
    rig = settings.rig
    return TrialDescriptor(
        trial_id=trial.trial_id, sweep_id=sweep_id, trial_index=trial_index,
        arm=trial.arm_key, family=trial.family, params=dict(trial.params),
        design_f1_hz=trial.task.design_f1_hz, theta_m_rad=trial.task.theta_m_rad,
        t_m_s=profile.t_m_s,
        t_r_s=settings.t_r_s, t_a_s=t_a, t_c_s=t_c, t_d_s=t_d,
        omega_max_radps=profile.omega_max_radps,
        n_ticks=trial_tick_count(t_m_s=profile.t_m_s, t_r_s=settings.t_r_s,
                                 control_rate_hz=rig.control_rate_hz),
        control_rate_hz=rig.control_rate_hz, progress_every_ticks=progress_every_ticks,
        daq_rate_hz=config.sample_rate_hz, daq_start_offset_s=config.start_offset_s,
        daq_clock_drift_ppm=config.clock_drift_ppm,
        daq_anti_alias_hz=config.anti_alias_hz if config.anti_alias_enabled else None,
        daq_range_g=config.range_g, daq_bits=config.bits, noise_rms_mg=config.noise_rms_mg,
        noise_seed=config.seed, cutoff_hz=settings.cutoff_hz,
        filter_order=settings.filter_order,
        plant_calibrate_f1_hz=settings.plant_target_hz(arm),
        plant_n_modes=settings.n_modes, plant_n_elements=settings.n_elements,
        arm_definition=_text_of(arm, arm_to_json),
        task_definition="{}" if task is None else _text_of(task, _task_json),
        bag_dir=str(bag_dir), rig=rig,
        profile_definition=_json({} if trial.definition is None else trial.definition),
        reference_rule=_json({} if reference is None else rule_to_mapping(reference)))


def _json(value: object) -> str:
    return json.dumps(value, allow_nan=False, separators=(",", ":"))


def _task_json(task: TaskDefinition) -> str:
    return _json(task_to_mapping(task))


_T = TypeVar("_T")
_TEXTS: dict[tuple[int, Callable[..., str]], tuple[object, str]] = {}
"""The definition text of each arm and task a sweep's trials were described with, by the
object's identity (kept alive here, so the id stays its own): every trial of an arm carries
the same text, ≈ 0.35 ms to write. Not by equality: an arm equal to another (0.0 == -0.0)
may still write other text."""
_TEXTS_MAX = 64


def _text_of(value: _T, write: Callable[[_T], str]) -> str:
    """``write(value)`` of an immutable value, written once per object."""
    key = (id(value), write)
    hit = _TEXTS.get(key)
    if hit is not None and hit[0] is value:
        return hit[1]
    if len(_TEXTS) >= _TEXTS_MAX:
        _TEXTS.clear()
    text = write(value)
    _TEXTS[key] = (value, text)
    return text


def trial_from_descriptor(descriptor: TrialDescriptor) -> Trial:
    """The trial a descriptor describes, rebuilt through the registry (exactly: every float
    travels as its repr); DescriptorError when it does not rebuild to the same trial id."""
    d = descriptor
    task = MoveTask(theta_m_rad=d.theta_m_rad, t_m_s=d.t_m_s, design_f1_hz=d.design_f1_hz)
    try:
        trial = rebuild_trial(d.arm, d.family, d.params, task=task,
                              definition=d.json_field("profile_definition") or None,
                              control_rate_hz=d.control_rate_hz)
    except ValueError as err:
        raise DescriptorError(f"trial {d.trial_id}: family {d.family} does not rebuild: "
                              f"{err}") from None
    if trial.trial_id != d.trial_id:
        raise DescriptorError(f"trial {d.trial_id}: family {d.family}, params and "
                              f"profile_definition rebuild trial {trial.trial_id}, not it")
    return trial
