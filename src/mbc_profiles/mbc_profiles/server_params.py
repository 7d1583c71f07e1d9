"""The profile server's parameters: the tables ProfileServer declares and ``--help`` prints.

SERVER_PARAMETERS are declared by every server (the sweep passes window … real_time on to its
servers and reuses their specs for its own parameters of the same name);
STANDALONE_PARAMETERS only by ``ros2 run mbc_profiles server`` (mbc_profiles.server_standalone),
whose values make a StandaloneJob. Kept apart from the node (mbc_profiles.server_node) so that
what reads or validates these options needs the tables, not the node.
"""

from __future__ import annotations

from dataclasses import dataclass

from mbc_daq.core.analysis import DEFAULT_RESIDUAL_TIME_S
from mbc_plant import rig_topics as rt
from mbc_plant.ros_params import ParamKind, ParamSpec
from mbc_profiles.sweep.output import DEFAULT_OUTPUT_ROOT

WINDOW = ParamSpec(
    name="window", default=rt.DEFAULT_WINDOW_TICKS, int_range=(2, rt.MAX_WINDOW_TICKS),
    description="Flow control: most ticks published ahead of the analyzer's last reported "
                "tick.")
PROGRESS_EVERY = ParamSpec(
    name="progress_every", default=rt.DEFAULT_PROGRESS_EVERY_TICKS,
    int_range=(1, rt.MAX_WINDOW_TICKS // 2), constraints="≤ window / 2",
    description="M: G-Link and analyzer report progress every M ticks (and at the last).")
TRIAL_TIMEOUT_S = ParamSpec(
    name="trial_timeout_s", default=30.0, float_range=(0.1, 3600.0),
    description="Longest silence (wall s, steady clock, also with use_sim_time: simulated "
                "time stops when the rig does) before a trial fails: no ready report, no "
                "analyzer progress, no result. The reason names who went silent.")
REAL_TIME = ParamSpec(
    name="real_time", default=False,
    description="Pace ticks on the wall clock at the control period (live viewing); false = "
                "as fast as flow control allows. Results are the same.")
READY_NODES = ParamSpec(
    name="ready_nodes", default=(rt.PLANT, rt.GLINK, rt.ANALYZER), kind=ParamKind.NAMES,
    description="Names of the nodes (in this server's namespace) whose mbc/ready reports a "
                "trial waits for.")
SERVER_PARAMETERS: tuple[ParamSpec, ...] = (WINDOW, PROGRESS_EVERY, TRIAL_TIMEOUT_S, REAL_TIME,
                                            READY_NODES)
"""What every ProfileServer declares (the sweep passes window … real_time on)."""

DEFAULT_TRIAL_TIMEOUT_S: float = TRIAL_TIMEOUT_S.default

T_R_S = ParamSpec(
    name="t_r_s", default=DEFAULT_RESIDUAL_TIME_S, float_range=(0.001, 60.0),
    description="Residual time t_r (s) after the motion, the window of the residual RMS; one "
                "value for every trial.")
NOISE_SEED = ParamSpec(
    name="noise_seed", default=0, int_range=(0, 2**31 - 1),
    description="Noise seed of the sweep; each trial's G-Link noise seed derives from it and "
                "the trial.")
TRIAL_ID = ParamSpec(
    name="trial_id", default="L363-M1-rz1-z0.1-rc0",
    description="The trial to run, by id (as in summary.json): any parameters of a "
                "registered family on the arm of arm_file / task_file, on the grid or not, "
                "e.g. L500-M2-rn1.5 or L363-M2-rn1.25; L363-trajectory with trajectory.")
ARM_FILE = ParamSpec(
    name="arm_file", default="",
    description="Arm file of the trial's arm (docs/ARM_AND_TASK_FILES.md); empty = the "
                "paper's shipped arm named by trial_id.")
TASK_FILE = ParamSpec(
    name="task_file", default="",
    description="Task file of that arm (θ_m, t_m, design f1); empty = the shipped task of "
                "the arm named by trial_id.")
TRAJECTORY = ParamSpec(
    name="trajectory", default="",
    description="For a trajectory trial (trial_id <arm>-trajectory or <arm>-trajectory-<digest>): "
                "its file, a CSV, YAML or rosbag2 bag as the sweep's (docs/TRAJECTORIES.md).")
TRAJECTORY_JOINT = ParamSpec(
    name="trajectory_joint", default="",
    description="The joint of a JointTrajectory with several; empty = its only joint.")
TRAJECTORY_TOPIC = ParamSpec(
    name="trajectory_topic", default="",
    description="The bag topic of the JointTrajectory; empty = the bag's only one.")
OUTPUT_DIR = ParamSpec(
    name="output_dir", default=str(DEFAULT_OUTPUT_ROOT),
    description="Directory that receives the trial's bag, as <output_dir>/<trial_id>/.")
STANDALONE_PARAMETERS: tuple[ParamSpec, ...] = (TRIAL_ID, ARM_FILE, TASK_FILE, TRAJECTORY,
                                                TRAJECTORY_JOINT, TRAJECTORY_TOPIC, OUTPUT_DIR,
                                                T_R_S, NOISE_SEED)
"""What ``ros2 run mbc_profiles server`` declares besides SERVER_PARAMETERS."""


@dataclass(frozen=True)
class StandaloneJob:
    """Parameters of ``ros2 run mbc_profiles server`` (one trial of any arm and task)."""

    trial_id: str
    arm_file: str
    task_file: str
    output_dir: str
    t_r_s: float
    noise_seed: int
    trajectory: str = ""
    trajectory_joint: str = ""
    trajectory_topic: str = ""
