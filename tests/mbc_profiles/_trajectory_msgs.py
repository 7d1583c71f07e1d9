"""JointTrajectory messages for the trajectory tests (one joint, the given samples)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def joint_trajectory_message(t: np.ndarray, positions: np.ndarray,
                             velocities: np.ndarray | None = None) -> JointTrajectory:
    msg = JointTrajectory(joint_names=["joint1"])
    for i, ti in enumerate(t):
        sec = int(ti)
        nanosec = round((float(ti) - sec) * 1e9)
        msg.points.append(JointTrajectoryPoint(
            positions=[float(positions[i])],
            velocities=[] if velocities is None else [float(velocities[i])],
            time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return msg
