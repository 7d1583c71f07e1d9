"""A ``trajectory_msgs/JointTrajectory`` as plain data (the dict ``ros2 topic echo`` prints).

Fields read: ``joint_names`` (a list of names), ``points`` (a list), and per point
``positions`` (one number per joint), ``velocities`` and ``accelerations`` (empty, or one
number per joint), ``time_from_start: {sec: int, nanosec: int}`` (0 ≤ nanosec < 10⁹).
``header`` and ``effort`` are allowed and ignored; any other field is an error. With several
joints, ``joint`` chooses one (the error lists the names). Every point must carry the same
fields (all with velocities or none, all with accelerations or none); the interpolation
follows from them (:mod:`mbc_profiles.core.trajectory`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from mbc_profiles.core.trajectory import TrajectoryError, TrajectorySamples, position_samples
from mbc_profiles.trajectory_io.errors import TrajectoryFileError

MESSAGE_FIELDS = frozenset({"header", "joint_names", "points"})
POINT_FIELDS = frozenset({"positions", "velocities", "accelerations", "effort",
                          "time_from_start"})
NANOSEC_PER_SEC = 1_000_000_000


def is_joint_trajectory(data: object) -> bool:
    """True for a mapping shaped like a JointTrajectory (has joint_names and points)."""
    return isinstance(data, Mapping) and "joint_names" in data and "points" in data


def _int_field(where: str, value: object, *, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TrajectoryFileError(f"{where} = {value!r} must be an integer")
    if value < low or (high is not None and value >= high):
        upper = "" if high is None else f", < {high}"
        raise TrajectoryFileError(f"{where} = {value} is outside [≥ {low}{upper}]")
    return value


def _time_from_start(where: str, value: object) -> float:
    if not isinstance(value, Mapping) or set(value) != {"sec", "nanosec"}:
        raise TrajectoryFileError(f"{where} must be {{sec: int, nanosec: int}}, got {value!r}")
    sec = _int_field(f"{where}.sec", value["sec"], low=0)
    nanosec = _int_field(f"{where}.nanosec", value["nanosec"], low=0, high=NANOSEC_PER_SEC)
    return sec + nanosec / NANOSEC_PER_SEC


def _numbers(where: str, value: object, n_joints: int, *, optional: bool) -> list[float] | None:
    if value is None or (optional and isinstance(value, Sequence) and len(value) == 0):
        if optional:
            return None
        raise TrajectoryFileError(f"{where} is missing; give one number per joint")
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise TrajectoryFileError(f"{where} must be a list of numbers, got {value!r}")
    if len(value) != n_joints:
        raise TrajectoryFileError(f"{where} has {len(value)} value(s) for {n_joints} joint(s)")
    out: list[float] = []
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise TrajectoryFileError(f"{where}[{i}] = {x!r} is not a number")
        out.append(float(x))
    return out


def _carried(fields: tuple[bool, bool]) -> str:
    names = [n for n, on in zip(("velocities", "accelerations"), fields, strict=True) if on]
    return " and ".join(names) if names else "positions only"


def joint_trajectory_samples(message: Mapping[str, Any], *, source: str,
                             joint: str | None = None) -> TrajectorySamples:
    """The samples of one joint of a JointTrajectory dict (module doc)."""
    unknown = sorted(set(message) - MESSAGE_FIELDS)
    if unknown:
        raise TrajectoryFileError(f"{source}: unknown JointTrajectory field(s) "
                                  f"{', '.join(unknown)}; allowed: "
                                  f"{', '.join(sorted(MESSAGE_FIELDS))}")
    names = message["joint_names"]
    if (isinstance(names, str) or not isinstance(names, Sequence) or not names
            or not all(isinstance(n, str) for n in names)):
        raise TrajectoryFileError(f"{source}: joint_names must be a non-empty list of names, "
                                  f"got {names!r}")
    if len(set(names)) != len(names):
        raise TrajectoryFileError(f"{source}: joint_names {list(names)} repeats a name")
    if joint is None:
        if len(names) > 1:
            raise TrajectoryFileError(f"{source}: {len(names)} joints ({', '.join(names)}); "
                                      "choose one with the joint option")
        index = 0
    elif joint in names:
        index = list(names).index(joint)
    else:
        raise TrajectoryFileError(f"{source}: no joint {joint!r}; joint_names: "
                                  f"{', '.join(names)}")
    points = message["points"]
    if isinstance(points, str) or not isinstance(points, Sequence):
        raise TrajectoryFileError(f"{source}: points must be a list, got {points!r}")
    t: list[float] = []
    cols: dict[str, list[float]] = {"positions": [], "velocities": [], "accelerations": []}
    first_fields: tuple[bool, bool] | None = None
    for i, point in enumerate(points):
        where = f"{source}: points[{i}]"
        if not isinstance(point, Mapping):
            raise TrajectoryFileError(f"{where} must be a mapping, got {point!r}")
        extra = sorted(set(point) - POINT_FIELDS)
        if extra:
            raise TrajectoryFileError(f"{where}: unknown field(s) {', '.join(extra)}; allowed: "
                                      f"{', '.join(sorted(POINT_FIELDS))}")
        if "time_from_start" not in point:
            raise TrajectoryFileError(f"{where}.time_from_start is missing")
        t.append(_time_from_start(f"{where}.time_from_start", point["time_from_start"]))
        values = {name: _numbers(f"{where}.{name}", point.get(name), len(names),
                                 optional=name != "positions")
                  for name in cols}
        fields = (values["velocities"] is not None, values["accelerations"] is not None)
        if first_fields is None:
            first_fields = fields
        elif fields != first_fields:
            raise TrajectoryFileError(
                f"{where} carries {_carried(fields)} but points[0] carries "
                f"{_carried(first_fields)}; give every point the same fields")
        for name, v in values.items():
            if v is not None:
                cols[name].append(v[index])
    label = f"{source} (joint {names[index]})" if len(names) > 1 else source
    try:
        return position_samples(
            t, cols["positions"],
            velocities=cols["velocities"] if first_fields and first_fields[0] else None,
            accelerations=cols["accelerations"] if first_fields and first_fields[1] else None,
            source=label, time_name="points[].time_from_start",
            names=("points[].positions", "points[].velocities", "points[].accelerations"))
    except TrajectoryFileError:
        raise
    except TrajectoryError as error:
        raise TrajectoryFileError(str(error)) from None
