"""A trajectory equal to a Modification-3 design gives the design's residual RMS, to the
cell-averaging tolerance derived in mbc_profiles.core.trajectory (batch chain, L363):

    |RMS_traj − RMS_design| ≤ π f1 h RMS_design + Σ_j |Δα_j| (h² / 8) P,

f1 the plant's mode 1, h = 1 / f_c, Δα_j the slope changes at the design's interior breakpoints
off the tick grid, P the residual RMS per radian of a one-cell joint-angle pulse at t_m − h
(the chain's own figure, computed here from the plant's sensor truth). The output is made
fine (24 bits) so that only the cell averaging differs; both runs share the trial id and so
the G-Link noise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from mbc_daq.bag import QosDescription, Rosbag2McapWriter
from mbc_daq.core.analysis import residual_rms
from mbc_plant.core.plant import PlantModel, simulate
from mbc_plant.core.rig import AnalogOutput, Rig
from mbc_profiles.core.command import command_volts
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import ProfileDesign, modification_3
from mbc_profiles.core.trajectory import position_samples, trajectory_profile
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.trajectory_io.bag_topic import JOINT_TRAJECTORY_TYPE
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory
from tests.mbc_profiles._trajectory_msgs import joint_trajectory_message
from tests.paper import arm_case

ARM = "L363"
THETA_M = math.radians(60.0)
T_M = 1.0
F1_DESIGN = 6.839
SETTINGS = SweepSettings(rig=Rig(output=AnalogOutput(bits=24)))
H = 1.0 / SETTINGS.rig.control_rate_hz


@pytest.fixture(scope="module")
def plant() -> PlantModel:
    return SETTINGS.build_plant(arm_case(ARM).model)


def _rms(trial_id: str, profile: MotionProfile, plant: PlantModel) -> float:
    """The batch chain's residual RMS of a move, under a given trial id (so its noise)."""
    task = MoveTask(theta_m_rad=THETA_M, t_m_s=T_M, design_f1_hz=F1_DESIGN)
    trial = Trial(trial_id=trial_id, arm_key=ARM, family="test", params={}, task=task,
                  profile=profile)
    run = run_trial(trial, plant=plant, settings=SETTINGS)
    assert run.feasible, run.rig_check.feasibility.reason
    assert run.residual is not None
    return run.residual.rms_mps2


def _pulse_rms_per_rad(plant: PlantModel) -> float:
    """P: residual RMS (sensor truth, 1 kHz, the analysis filter) per rad of a one-cell pulse."""
    n = round((T_M + SETTINGS.t_r_s) / H) + 1
    area_rad = 1e-5
    omega = np.zeros(n)
    omega[round(T_M / H) - 1] = area_rad / H
    out = simulate(plant, command_volts(omega, rig=SETTINGS.rig))
    t = np.arange(n) * H
    res = residual_rms(t, out.sensor_specific_force_mps2[:, 0], t_m_s=T_M,
                       sample_rate_hz=SETTINGS.rig.control_rate_hz, t_r_s=SETTINGS.t_r_s)
    return res.rms_mps2 / area_rad


def _bound(design: ProfileDesign, rms_design: float, plant: PlantModel) -> float:
    f1 = float(plant.modes.frequencies_hz[0])
    alpha = design.peak_abs_alpha_radps2
    interior = [b for b in (design.t_a_s, design.t_a_s + design.t_c_s)
                if abs(b / H - round(b / H)) > 1e-9]
    kinks = alpha * len(interior) if design.t_c_s > 0 else 2.0 * alpha * (len(interior) > 0)
    return math.pi * f1 * H * rms_design + kinks * H**2 / 8.0 * _pulse_rms_per_rad(plant)


@pytest.mark.parametrize(("r_z", "zeta"), [(1.0, 0.1), (2.0, 0.1), (3.0, 0.8)])
def test_trajectory_sampled_on_the_ticks_gives_the_designs_rms(plant: PlantModel, r_z: float,
                                                               zeta: float) -> None:
    design = modification_3(theta_m_rad=THETA_M, t_m_s=T_M, f1_hz=F1_DESIGN, r_z=r_z,
                            zeta=zeta)
    t = np.arange(round(T_M / H) + 1) * H
    traj = trajectory_profile(position_samples(t, design.theta_rad(t)), theta_m_rad=THETA_M,
                              t_m_s=T_M, control_rate_hz=SETTINGS.rig.control_rate_hz)
    trial_id = f"{ARM}-M3-rz{r_z:g}-z{zeta:g}"
    rms_design = _rms(trial_id, design, plant)
    rms_traj = _rms(trial_id, traj, plant)
    bound = _bound(design, rms_design, plant)
    assert abs(rms_traj - rms_design) <= bound
    # the bound is a bound, not a tuned number: it is not met by a plainly different move
    other = modification_3(theta_m_rad=THETA_M, t_m_s=T_M, f1_hz=F1_DESIGN * 1.05, r_z=r_z,
                           zeta=zeta)
    assert abs(_rms(trial_id, other, plant) - rms_design) > bound


def test_joint_trajectory_from_a_bag_gives_the_designs_rms(plant: PlantModel,
                                                           tmp_path: Path) -> None:
    """Four waypoints with velocities at the breakpoints: the cubic Hermite is the design's θ."""
    design = modification_3(theta_m_rad=THETA_M, t_m_s=T_M, f1_hz=F1_DESIGN, r_z=1.0, zeta=0.1)
    tb = np.array([0.0, design.t_a_s, design.t_a_s + design.t_c_s, T_M])
    velocities = np.array([0.0, design.omega_max_radps, design.omega_max_radps, 0.0])
    msg = joint_trajectory_message(tb, 0.25 + design.theta_rad(tb), velocities)
    bag = tmp_path / "traj_bag"
    with Rosbag2McapWriter(bag, fsync=False) as writer:
        writer.add_topic("/traj", JOINT_TRAJECTORY_TYPE, qos=QosDescription(depth=1))
        writer.write("/traj", serialize_message(msg), log_time_ns=0)
    samples = load_trajectory(TrajectorySource(path=bag))
    traj = trajectory_profile(samples, theta_m_rad=THETA_M, t_m_s=T_M,
                              control_rate_hz=SETTINGS.rig.control_rate_hz)
    assert traj.feasible, traj.feasibility.reason
    trial_id = f"{ARM}-M3-rz1-z0.1"
    rms_design = _rms(trial_id, design, plant)
    assert abs(_rms(trial_id, traj, plant) - rms_design) <= _bound(design, rms_design, plant)
