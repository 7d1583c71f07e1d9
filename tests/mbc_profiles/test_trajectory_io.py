"""Trajectory readers (mbc_profiles.trajectory_io): CSV, YAML samples, JointTrajectory in YAML
and in a bag, each strict, with errors naming the file and the line, column or field."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory

from mbc_daq.bag import QosDescription, Rosbag2McapWriter
from mbc_profiles.core.profiles import modification_3
from mbc_profiles.core.trajectory import (
    SampleKind,
    TrajectorySamples,
    position_samples,
    speed_samples,
    trajectory_profile,
)
from mbc_profiles.trajectory_io.bag_topic import JOINT_TRAJECTORY_TYPE
from mbc_profiles.trajectory_io.errors import TrajectoryFileError
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory
from tests.foundation._support import REPO_ROOT
from tests.mbc_profiles._trajectory_msgs import joint_trajectory_message


def _load(path: Path, **kw: Any) -> TrajectorySamples:
    return load_trajectory(TrajectorySource(path=path, **kw))


def _raises(path: Path, message: str, **kw: Any) -> None:
    with pytest.raises(TrajectoryFileError, match=re.escape(message)):
        _load(path, **kw)


def test_csv_angle_and_speed_columns(tmp_path: Path) -> None:
    theta = tmp_path / "a.csv"
    theta.write_text("t_s,theta_rad\n0,0\n0.5,0.25\n1.0,1.0\n\n")
    assert _load(theta) == position_samples([0, 0.5, 1], [0, 0.25, 1], source=str(theta))
    speed = tmp_path / "w.csv"
    speed.write_text("t_s, omega_radps\n0, 0\n0.5, 2\n1, 0\n")
    assert _load(speed) == speed_samples([0, 0.5, 1], [0, 2, 0], source=str(speed))
    full = tmp_path / "q.csv"
    full.write_text("t_s,theta_rad,omega_radps,alpha_radps2\n0,0,0,0\n1,1,0,0\n")
    loaded = _load(full)
    assert loaded.kind is SampleKind.POSITIONS_VELOCITIES_ACCELERATIONS


def test_csv_errors_name_the_line_and_column(tmp_path: Path) -> None:
    f = tmp_path / "t.csv"
    f.write_text("time,theta\n0,0\n")
    _raises(f, f"{f}: line 1: header 'time,theta' is not one of t_s,theta_rad;")
    f.write_text("t_s,theta_rad\n0,0\n0.5,x\n")
    _raises(f, f"{f}: line 3, column theta_rad: 'x' is not a number")
    f.write_text("t_s,theta_rad\n0,0\n0.5\n")
    _raises(f, f"{f}: line 3: 1 cell(s), the header t_s,theta_rad has 2")
    f.write_text("t_s,theta_rad\n0,0\n0.5,0.1\n0.4,0.2\n1.0,0.3\n")
    _raises(f, f"{f}: t_s is not strictly increasing: t_s[2] = 0.4 ≤ t_s[1] = 0.5")
    f.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    _raises(f, f"{f}: not a text file (not UTF-8)")


def test_not_a_csv_or_yaml_file_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "move.txt"
    f.write_text("t_s,theta_rad\n0,0\n1,1\n")
    _raises(f, f"{f}: not a trajectory file (.txt): give a CSV (.csv), a YAML (.yaml, .yml) "
               "file or a rosbag2 bag directory")
    _raises(tmp_path / "none.csv", "none.csv: no such file")
    _raises(tmp_path, "a directory that is not a rosbag2 bag")


def test_yaml_list_of_samples(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("- {t_s: 0, theta_rad: 0, omega_radps: 0}\n"
                 "- {t_s: 1.0, theta_rad: 1.0, omega_radps: 0}\n")
    assert _load(f) == position_samples([0, 1], [0, 1], velocities=[0, 0], source=str(f))
    f.write_text("- {t_s: 0, theta_rad: 0}\n- {t_s: 1.0, omega_radps: 1.0}\n")
    _raises(f, f"{f}: sample [1] has keys t_s, omega_radps, sample [0] has t_s, theta_rad")
    f.write_text("- {t_s: 0, theta_rad: 0}\n- {t_s: 1.0, theta_rad: one}\n")
    _raises(f, f"{f}: sample [1].theta_rad = 'one' is not a number")
    f.write_text("- {t_s: 0, theta_rad: 0\n")
    _raises(f, f"{f}: line 2, column 1: not valid YAML")
    f.write_text("just: text\n")
    _raises(f, "a trajectory YAML file is a list of samples")


def _echo(points: list[dict[str, object]], names: list[str] | None = None) -> str:
    """What `ros2 topic echo --once /traj > f.yaml` writes, ending in '---'."""
    message = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
               "joint_names": names or ["joint1"], "points": points}
    return yaml.safe_dump(message, sort_keys=False) + "---\n"


def _point(t: float, p: list[float], v: list[float] | None = None) -> dict[str, object]:
    sec = int(t)
    return {"positions": p, "velocities": v or [], "accelerations": [], "effort": [],
            "time_from_start": {"sec": sec, "nanosec": round((t - sec) * 1e9)}}


def test_joint_trajectory_yaml_with_a_joint_choice(tmp_path: Path) -> None:
    f = tmp_path / "jt.yaml"
    f.write_text(_echo([_point(0.0, [0.3, 0.0], [0.0, 0.0]), _point(1.25, [1.3, 2.0], [0, 0])],
                       names=["shoulder", "elbow"]))
    _raises(f, f"{f}: 2 joints (shoulder, elbow); choose one with the joint option")
    _raises(f, f"{f}: no joint 'wrist'; joint_names: shoulder, elbow", joint="wrist")
    samples = _load(f, joint="elbow")
    assert samples == position_samples([0, 1.25], [0.0, 2.0], velocities=[0, 0],
                                       source=f"{f} (joint elbow)")


def test_joint_trajectory_errors_name_the_field(tmp_path: Path) -> None:
    f = tmp_path / "jt.yaml"
    f.write_text(_echo([_point(0, [0.0], [0.0]), _point(1, [1.0])]))
    _raises(f, f"{f}: points[1] carries positions only but points[0] carries velocities; give "
               "every point the same fields")
    bad = _point(1, [1.0])
    bad["time_from_start"] = {"sec": 1, "nanosec": 1_000_000_000}
    f.write_text(_echo([_point(0, [0.0]), bad]))
    _raises(f, f"{f}: points[1].time_from_start.nanosec = 1000000000 is outside")
    f.write_text(_echo([_point(0, [0.0]), _point(1, [1.0, 2.0])]))
    _raises(f, f"{f}: points[1].positions has 2 value(s) for 1 joint(s)")
    f.write_text(_echo([_point(0, [0.0]), _point(1, [1.0])]) + _echo([_point(0, [0.0])]))
    _raises(f, f"{f}: 2 YAML documents; a trajectory file holds one")
    f.write_text(_echo([_point(0.5, [0.0]), _point(0.25, [1.0])]))
    _raises(f, f"{f}: points[].time_from_start[0] = 0.5; the move starts at t = 0 s")


def _bag_with(tmp_path: Path, messages: list[JointTrajectory], topic: str = "/arm/traj") -> Path:
    bag_dir = tmp_path / "bag"
    with Rosbag2McapWriter(bag_dir, fsync=False) as bag:
        bag.add_topic(topic, JOINT_TRAJECTORY_TYPE, qos=QosDescription(depth=1))
        for i, msg in enumerate(messages):
            bag.write(topic, serialize_message(msg), log_time_ns=i)
    return bag_dir


def test_joint_trajectory_from_a_bag_topic(tmp_path: Path) -> None:
    t = np.array([0.0, 0.4, 1.0])
    msg = joint_trajectory_message(t, np.array([0.1, 0.5, 1.1]), np.array([0.0, 1.0, 0.0]))
    bag = _bag_with(tmp_path, [msg])
    samples = _load(bag)
    assert samples == position_samples(t, [0.1, 0.5, 1.1], velocities=[0, 1, 0],
                                       source=f"{bag}:/arm/traj[0]")
    _raises(bag, f"{bag}: no topic '/other'; its topics: /arm/traj", topic="/other")


def test_a_bag_topic_with_two_messages_asks_which(tmp_path: Path) -> None:
    msg = joint_trajectory_message(np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    bag = _bag_with(tmp_path, [msg, msg])
    _raises(bag, f"{bag}: topic /arm/traj holds 2 messages; name the one to run")
    second = joint_trajectory_message(np.array([0.0, 2.0]), np.array([0.0, 3.0]))
    bag2 = _bag_with(tmp_path / "two", [msg, second])
    assert load_trajectory(TrajectorySource(path=bag2, index=1)) == position_samples(
        [0.0, 2.0], [0.0, 3.0], source=f"{bag2}:/arm/traj[1]")


@pytest.mark.parametrize("name", ["L363-M3-rz1-z0.1_omega.csv",
                                  "L363-M3-rz1-z0.1_joint_trajectory.yaml"])
def test_shipped_examples_are_the_m3_design(name: str) -> None:
    """docs/examples: the L363 M3 r_z = 1, ζ = 0.1 design as speed samples and as a
    JointTrajectory (the README's example); both give the design's exact cell averages."""
    design = modification_3(theta_m_rad=math.radians(60.0), t_m_s=1.0, f1_hz=6.839, r_z=1.0,
                            zeta=0.1)
    samples = load_trajectory(TrajectorySource(path=REPO_ROOT / "docs" / "examples" / name))
    profile = trajectory_profile(samples, theta_m_rad=design.theta_m_rad, t_m_s=1.0,
                                 control_rate_hz=1000.0)
    assert profile.feasible, profile.feasibility.reason
    ticks = np.arange(1001) / 1000.0
    exact = 1000.0 * np.diff(design.theta_rad(ticks))
    # the JointTrajectory's times are whole nanoseconds: t_a moves by < 0.5 ns
    np.testing.assert_allclose(profile.cells_radps, exact, rtol=0, atol=1e-8)
