"""One entry point for every trajectory source: by what the path is (a registry, not a branch).

* a rosbag2 bag directory (``metadata.yaml`` or an ``.mcap`` file inside): the
  JointTrajectory on ``topic`` (:mod:`mbc_profiles.trajectory_io.bag_topic`);
* ``*.csv``: :mod:`mbc_profiles.trajectory_io.csv_file`;
* ``*.yaml`` / ``*.yml``: a list of samples or a JointTrajectory
  (:mod:`mbc_profiles.trajectory_io.yaml_file`).

Anything else is refused naming the file and what is accepted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mbc_daq.bag import is_bag_dir
from mbc_profiles.core.trajectory import TrajectorySamples
from mbc_profiles.trajectory_io.bag_topic import read_bag_trajectory
from mbc_profiles.trajectory_io.csv_file import read_trajectory_csv
from mbc_profiles.trajectory_io.errors import TrajectoryFileError
from mbc_profiles.trajectory_io.yaml_file import read_trajectory_yaml


@dataclass(frozen=True, kw_only=True)
class TrajectorySource:
    """Where a trajectory comes from: a file or bag, and the choices inside it."""

    path: Path
    joint: str | None = None
    """The joint of a JointTrajectory with several."""
    topic: str | None = None
    """The bag topic (default: the bag's only JointTrajectory topic)."""
    index: int | None = None
    """Which message of the bag topic (default: the topic must hold exactly one)."""


_Reader = Callable[[TrajectorySource], TrajectorySamples]


def _csv(source: TrajectorySource) -> TrajectorySamples:
    if source.joint is not None or source.topic is not None or source.index is not None:
        raise TrajectoryFileError(f"{source.path}: a CSV file holds one joint and no topics; "
                                  "drop the joint / topic / index options")
    return read_trajectory_csv(source.path)


def _yaml(source: TrajectorySource) -> TrajectorySamples:
    if source.topic is not None or source.index is not None:
        raise TrajectoryFileError(f"{source.path}: the topic and index options apply to a "
                                  "bag; this is a YAML file")
    return read_trajectory_yaml(source.path, joint=source.joint)


def _bag(source: TrajectorySource) -> TrajectorySamples:
    return read_bag_trajectory(source.path, topic=source.topic, joint=source.joint,
                               index=source.index)


FILE_READERS: dict[str, _Reader] = {".csv": _csv, ".yaml": _yaml, ".yml": _yaml}
"""Trajectory file readers by suffix (lower case)."""


def load_trajectory(source: TrajectorySource) -> TrajectorySamples:
    """The samples of a trajectory file or bag (module doc)."""
    path = source.path
    if path.is_dir():
        if is_bag_dir(path):
            return _bag(source)
        raise TrajectoryFileError(f"{path}: a directory that is not a rosbag2 bag (no "
                                  "metadata.yaml or .mcap file); give a .csv or .yaml file "
                                  "or a bag directory")
    if not path.exists():
        raise TrajectoryFileError(f"{path}: no such file")
    reader = FILE_READERS.get(path.suffix.lower())
    if reader is None:
        raise TrajectoryFileError(
            f"{path}: not a trajectory file ({path.suffix or 'no suffix'}): give a CSV (.csv), "
            "a YAML (.yaml, .yml) file or a rosbag2 bag directory (docs/TRAJECTORIES.md)")
    return reader(source)
