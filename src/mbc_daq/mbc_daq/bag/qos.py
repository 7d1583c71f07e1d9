"""Offered QoS profiles in the form rosbag2 (metadata version 9) records them.

rosbag2 stores, per topic, the list of QoS profiles its publishers offered. Version 9 writes
each profile as a mapping with policy *names* (``rmw_qos_*_policy_to_str``: ``keep_last``,
``reliable``, ``volatile``, ``automatic``, ...; ``unknown`` for UNKNOWN) and durations as
``{sec, nsec}`` (``rosbag2_storage/qos.cpp``). The same list, dumped as a YAML string, is the
MCAP channel metadata ``offered_qos_profiles``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.qos import QoSProfile

from mbc_daq.bag.errors import InvalidQosError
from mbc_plant.sim_time import NS_PER_S

INFINITE_DURATION_NS = (1 << 63) - 1
"""RMW_DURATION_INFINITE ({9223372036, 854775807}) as nanoseconds; rclpy.duration.Infinite."""

HISTORY_POLICIES = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY_POLICIES = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY_POLICIES = ("system_default", "transient_local", "volatile", "unknown",
                       "best_available")
LIVELINESS_POLICIES = ("system_default", "automatic", "manual_by_topic", "unknown",
                       "best_available")
# Index = the rmw enum value (rmw/types.h); used when a plain description gives integers.
# LIVELINESS value 2 (MANUAL_BY_NODE) is deprecated and has no name in rmw.
_LIVELINESS_BY_VALUE = {0: "system_default", 1: "automatic", 3: "manual_by_topic",
                        4: "unknown", 5: "best_available"}


@dataclass(frozen=True)
class QosDescription:
    """One offered QoS profile, independent of rclpy: policies by rmw name, times in ns.

    The defaults are those of rclpy's ``QoSProfile(depth=10)``: keep_last 10, reliable,
    volatile, liveliness system_default, every duration unspecified (0 = the RMW default).
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = "system_default"
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        _check_choice("history", self.history, HISTORY_POLICIES)
        _check_choice("reliability", self.reliability, RELIABILITY_POLICIES)
        _check_choice("durability", self.durability, DURABILITY_POLICIES)
        _check_choice("liveliness", self.liveliness, LIVELINESS_POLICIES)
        if not isinstance(self.depth, int) or isinstance(self.depth, bool) or not \
                0 <= self.depth < (1 << 64):
            raise InvalidQosError(f"depth = {self.depth!r} must be an integer in [0, 2**64)")
        for name in ("deadline_ns", "lifespan_ns", "liveliness_lease_duration_ns"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not \
                    0 <= value <= INFINITE_DURATION_NS:
                raise InvalidQosError(
                    f"{name} = {value!r} must be an integer number of nanoseconds in "
                    f"[0, {INFINITE_DURATION_NS}] (the latter = infinite)")
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise InvalidQosError("avoid_ros_namespace_conventions must be a bool")

    def to_v9_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 v9 writes, keys in its order (qos.cpp Rosbag2QoS::encode)."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration_dict(self.deadline_ns),
            "lifespan": _duration_dict(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration_dict(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }


QosLike = QoSProfile | QosDescription | Mapping[str, Any]
"""What add_topic accepts for one profile: rclpy QoSProfile, QosDescription, or a mapping
with QosDescription's field names or rosbag2's v9 keys ({sec, nsec} durations)."""


def qos_description(qos: QosLike) -> QosDescription:
    """Normalise one profile to a QosDescription."""
    if isinstance(qos, QosDescription):
        return qos
    if isinstance(qos, QoSProfile):
        return QosDescription(
            history=_policy_name(qos.history),
            depth=int(qos.depth),
            reliability=_policy_name(qos.reliability),
            durability=_policy_name(qos.durability),
            deadline_ns=int(qos.deadline.nanoseconds),
            lifespan_ns=int(qos.lifespan.nanoseconds),
            liveliness=_policy_name(qos.liveliness),
            liveliness_lease_duration_ns=int(qos.liveliness_lease_duration.nanoseconds),
            avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
        )
    if isinstance(qos, Mapping):
        return _from_mapping(qos)
    raise InvalidQosError(
        f"qos must be an rclpy QoSProfile, a QosDescription or a mapping, not "
        f"{type(qos).__name__}")


def offered_profiles(qos: QosLike | Sequence[QosLike]) -> tuple[QosDescription, ...]:
    """Normalise one profile or a sequence of them (one per publisher) to a tuple."""
    if isinstance(qos, (QoSProfile, QosDescription, Mapping)):
        return (qos_description(qos),)
    if not isinstance(qos, Sequence):
        raise InvalidQosError(
            f"qos must be a QoS profile or a sequence of them, not {type(qos).__name__}")
    return tuple(qos_description(q) for q in qos)


def _duration_dict(ns: int) -> dict[str, int]:
    return {"sec": ns // NS_PER_S, "nsec": ns % NS_PER_S}


def _check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise InvalidQosError(f"{name} = {value!r} is not one of {', '.join(allowed)}")


def _policy_name(policy: object) -> str:
    name = getattr(policy, "name", None)
    if not isinstance(name, str):
        raise InvalidQosError(f"QoS policy {policy!r} is not an rclpy policy enum")
    return name.lower()


_FIELDS_BY_KEY = {
    "history": "history", "depth": "depth", "reliability": "reliability",
    "durability": "durability", "liveliness": "liveliness",
    "avoid_ros_namespace_conventions": "avoid_ros_namespace_conventions",
    "deadline": "deadline_ns", "deadline_ns": "deadline_ns",
    "lifespan": "lifespan_ns", "lifespan_ns": "lifespan_ns",
    "liveliness_lease_duration": "liveliness_lease_duration_ns",
    "liveliness_lease_duration_ns": "liveliness_lease_duration_ns",
}
_POLICY_TABLES = {
    "history": dict(enumerate(HISTORY_POLICIES)),
    "reliability": dict(enumerate(RELIABILITY_POLICIES)),
    "durability": dict(enumerate(DURABILITY_POLICIES)),
    "liveliness": _LIVELINESS_BY_VALUE,
}


def _from_mapping(mapping: Mapping[str, Any]) -> QosDescription:
    kwargs: dict[str, Any] = {}
    for key, value in mapping.items():
        if key not in _FIELDS_BY_KEY:
            raise InvalidQosError(
                f"unknown QoS key {key!r}; allowed: {', '.join(sorted(_FIELDS_BY_KEY))}")
        field = _FIELDS_BY_KEY[key]
        if key in _POLICY_TABLES:
            value = _policy_value(key, value)
        elif key in ("deadline", "lifespan", "liveliness_lease_duration"):
            value = _duration_ns(key, value)
        kwargs[field] = value
    return QosDescription(**kwargs)


def _policy_value(key: str, value: object) -> str:
    if isinstance(value, bool):
        raise InvalidQosError(f"{key} = {value!r} is not a policy")
    if isinstance(value, int):
        table = _POLICY_TABLES[key]
        if value not in table:
            raise InvalidQosError(f"{key} = {value} is not an rmw enum value ({sorted(table)})")
        return table[value]
    if isinstance(value, str):
        return value.lower()
    raise InvalidQosError(f"{key} = {value!r} must be a policy name or rmw enum integer")


def _duration_ns(key: str, value: object) -> int:
    """{sec, nsec} (rosbag2 form) or integer nanoseconds; the RMW 'infinite' maps to 2**63-1."""
    if isinstance(value, Mapping):
        try:
            sec, nsec = int(value["sec"]), int(value["nsec"])
        except (KeyError, TypeError, ValueError):
            raise InvalidQosError(f"{key} = {value!r} must be {{sec: int, nsec: int}}") from None
        if sec < 0 or not 0 <= nsec < NS_PER_S:
            raise InvalidQosError(f"{key} = {value!r}: sec >= 0 and 0 <= nsec < 1e9 required")
        return min(sec * NS_PER_S + nsec, INFINITE_DURATION_NS)
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    raise InvalidQosError(f"{key} = {value!r} must be {{sec, nsec}} or integer nanoseconds")
