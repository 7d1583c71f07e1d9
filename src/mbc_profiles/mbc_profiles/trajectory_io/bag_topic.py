"""A ``trajectory_msgs/JointTrajectory`` read from a topic of a rosbag2 bag (MCAP).

The bag is read with this project's reader (:func:`mbc_daq.bag.iter_bag_messages`) and the
message deserialised by rclpy; it then goes through the same reader as a YAML file's
(:func:`mbc_profiles.trajectory_io.joint_trajectory.joint_trajectory_samples`). The topic
must hold exactly one JointTrajectory (or name the one with ``index``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from mbc_daq.bag import iter_bag_messages, read_bag_metadata
from mbc_daq.bag.errors import BagError
from mbc_profiles.core.trajectory import TrajectorySamples
from mbc_profiles.trajectory_io.errors import TrajectoryFileError
from mbc_profiles.trajectory_io.joint_trajectory import joint_trajectory_samples

JOINT_TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"


def _duration(d: Any) -> dict[str, int]:
    return {"sec": int(d.sec), "nanosec": int(d.nanosec)}


def message_dict(msg: JointTrajectory) -> dict[str, Any]:
    """The message as the dict ``ros2 topic echo`` prints (the fields the reader reads)."""
    return {
        "joint_names": list(msg.joint_names),
        "points": [{"positions": list(p.positions), "velocities": list(p.velocities),
                    "accelerations": list(p.accelerations),
                    "time_from_start": _duration(p.time_from_start)} for p in msg.points],
    }


def read_bag_trajectory(bag_dir: str | Path, *, topic: str | None = None,
                        joint: str | None = None, index: int | None = None
                        ) -> TrajectorySamples:
    """The samples of the JointTrajectory on ``topic`` of a bag (module doc).

    ``topic`` None: the bag's only JointTrajectory topic."""
    directory = Path(bag_dir)
    try:
        metadata = read_bag_metadata(directory)
    except (BagError, OSError, ValueError) as error:
        raise TrajectoryFileError(f"{directory}: not a readable rosbag2 bag: {error}") from None
    typed = {t.name: t.type for t in metadata.topics}
    trajectories = sorted(n for n, ty in typed.items() if ty == JOINT_TRAJECTORY_TYPE)
    if topic is None:
        if len(trajectories) != 1:
            raise TrajectoryFileError(
                f"{directory}: {len(trajectories)} {JOINT_TRAJECTORY_TYPE} topics"
                + (f" ({', '.join(trajectories)})" if trajectories else "")
                + "; name one with the topic option")
        topic = trajectories[0]
    elif topic not in typed:
        raise TrajectoryFileError(f"{directory}: no topic {topic!r}; its topics: "
                                  f"{', '.join(sorted(typed))}")
    elif typed[topic] != JOINT_TRAJECTORY_TYPE:
        raise TrajectoryFileError(f"{directory}: topic {topic} is {typed[topic]}, not "
                                  f"{JOINT_TRAJECTORY_TYPE}")
    messages = [m for m in iter_bag_messages(directory, topics=[topic], metadata=metadata)]
    if index is None:
        if len(messages) != 1:
            raise TrajectoryFileError(f"{directory}: topic {topic} holds {len(messages)} "
                                      "messages; name the one to run with the index option")
        index = 0
    if not 0 <= index < len(messages):
        raise TrajectoryFileError(f"{directory}: index {index} is outside [0, "
                                  f"{len(messages) - 1}] (topic {topic}: {len(messages)} "
                                  "messages)")
    msg = deserialize_message(messages[index].cdr_bytes, JointTrajectory)
    return joint_trajectory_samples(message_dict(msg), source=f"{directory}:{topic}[{index}]",
                                    joint=joint)
