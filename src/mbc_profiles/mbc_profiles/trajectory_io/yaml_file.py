"""Trajectory YAML files: a list of samples, or a ``trajectory_msgs/JointTrajectory``.

* **A list of samples**, one mapping per sample, every one with the same keys: ``t_s`` and
  ``theta_rad`` (optionally ``omega_radps``, then optionally ``alpha_radps2``), or ``t_s`` and
  ``omega_radps`` — the CSV columns (:mod:`mbc_profiles.trajectory_io.csv_file`) as keys::

      - {t_s: 0.0, theta_rad: 0.0}
      - {t_s: 0.001, theta_rad: 2.1e-6}

* **A JointTrajectory** as ``ros2 topic echo`` prints it (``joint_names``, ``points``, …:
  :mod:`mbc_profiles.trajectory_io.joint_trajectory`). A file of several echoed messages
  (separated by ``---``) is refused: keep the one to run.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import yaml

from mbc_profiles.core.trajectory import TrajectoryError, TrajectorySamples
from mbc_profiles.trajectory_io.columns import COLUMN_SETS, columns_text, samples_from_columns
from mbc_profiles.trajectory_io.errors import TrajectoryFileError
from mbc_profiles.trajectory_io.joint_trajectory import (
    is_joint_trajectory,
    joint_trajectory_samples,
)


def _documents(file: Path) -> list[object]:
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise TrajectoryFileError(f"{file}: not a text file (not UTF-8); a trajectory YAML "
                                  "file is text") from None
    except OSError as error:
        raise TrajectoryFileError(f"{file}: cannot be read: {error.strerror}") from None
    try:
        docs = [d for d in yaml.safe_load_all(text) if d is not None]
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise TrajectoryFileError(f"{file}: {where}not valid YAML ({problem})") from None
    return docs


def read_trajectory_yaml(path: str | Path, *, joint: str | None = None) -> TrajectorySamples:
    """The samples of a trajectory YAML file (module doc)."""
    file = Path(path)
    docs = _documents(file)
    if len(docs) != 1:
        raise TrajectoryFileError(f"{file}: {len(docs)} YAML documents; a trajectory file "
                                  "holds one (a list of samples or one JointTrajectory)")
    data = docs[0]
    if is_joint_trajectory(data):
        assert isinstance(data, Mapping)
        return joint_trajectory_samples(data, source=str(file), joint=joint)
    if joint is not None:
        raise TrajectoryFileError(f"{file}: the joint option applies to a JointTrajectory; "
                                  "this file is a list of samples")
    if not isinstance(data, list):
        raise TrajectoryFileError(
            f"{file}: a trajectory YAML file is a list of samples ({{t_s, theta_rad}} "
            "mappings) or a JointTrajectory (joint_names, points); got a "
            f"{type(data).__name__}")
    keys: tuple[str, ...] | None = None
    columns: list[list[float]] = []
    for i, row in enumerate(data):
        if not isinstance(row, Mapping):
            raise TrajectoryFileError(f"{file}: sample [{i}] must be a mapping such as "
                                      f"{{t_s: 0.0, theta_rad: 0.0}}, got {row!r}")
        row_keys = tuple(str(k) for k in row)
        if keys is None:
            keys = next((h for h in COLUMN_SETS if set(h) == set(row_keys)), None)
            if keys is None:
                raise TrajectoryFileError(
                    f"{file}: sample [0] has keys {', '.join(row_keys)}; give one of "
                    f"{columns_text(', ')}")
            columns = [[] for _ in keys]
        elif set(row_keys) != set(keys):
            raise TrajectoryFileError(f"{file}: sample [{i}] has keys {', '.join(row_keys)}, "
                                      f"sample [0] has {', '.join(keys)}; give every sample "
                                      "the same keys")
        for key, column in zip(keys, columns, strict=True):
            value = row[key]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TrajectoryFileError(f"{file}: sample [{i}].{key} = {value!r} is not a "
                                          "number")
            column.append(float(value))
    if keys is None:
        raise TrajectoryFileError(f"{file}: the list of samples is empty")
    try:
        return samples_from_columns(keys, columns, source=str(file))
    except TrajectoryFileError:
        raise
    except TrajectoryError as error:
        raise TrajectoryFileError(str(error)) from None
