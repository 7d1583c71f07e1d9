"""Offline analysis of rosbag2/MCAP bags: the residual RMS and reductions from bags alone.

A bag of a trial holds the G-Link samples as ``sensor_msgs/msg/Imu`` (header stamp = the
sample's aligned time, ``linear_acceleration`` in m/s², x = bending axis) and, when the
graph recorded it, the *trial descriptor*: on the ``/mbc/trial`` topic as a
``diagnostic_msgs/msg/DiagnosticStatus`` (name = trial id, values = one KeyValue per field,
the codec of mbc_plant.trial_descriptor) and in ``metadata.yaml`` ``custom_data`` (JSON
under :data:`DESCRIPTOR_KEY`, the live RMS under :data:`LIVE_RMS_KEY`). Only the fields of
:class:`TrialInfo` are read, leniently. A bag written by another tool (a real rig recording
converted to a bag) needs only an Imu topic; t_m is then given by the caller.

Time. Every sample's time is its header stamp converted by :func:`stamp_to_s`, the one
conversion the live analyzer uses too, so a live record and its bag give the same arrays and
the same RMS bit for bit. Stamps are first taken relative to ``t_start`` (default 0: the
graph's simulated time starts at the motion start) in integer nanoseconds, so epoch stamps of
a real recording lose no precision.

Sample rate: from the descriptor, else estimated from the stamps (median interval) and
snapped to the nearest G-Link rate when within :data:`RATE_SNAP_TOLERANCE`; the result says
which. The RMS itself is :func:`mbc_daq.core.analysis.residual_rms`, and the reference and
reductions of a sweep are :func:`mbc_daq.core.analysis.reduction_table`: nothing here
re-implements a figure of merit.
"""

from __future__ import annotations

import decimal
import json
import math
import multiprocessing
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu

from mbc_daq.bag import (
    BagMessage,
    BagMetadata,
    check_bag,
    iter_bag_messages,
    read_bag_metadata,
    read_fixed_size_messages,
)
from mbc_daq.bag.errors import BagError
from mbc_daq.bag.metadata import METADATA_FILENAME, is_bag_dir
from mbc_daq.core.analysis import (
    DEFAULT_RESIDUAL_TIME_S,
    AnalysisError,
    ReductionReport,
    ResidualRms,
    TrialMeasurement,
    reduction_table,
    residual_rms,
)
from mbc_daq.core.filters import POSTPROCESS_CUTOFF_HZ, POSTPROCESS_ORDER, FilterConfigError
from mbc_daq.core.glink import GLINK_SAMPLE_RATES_HZ, GLinkConfig
from mbc_plant.rig_cdr import (
    CdrCodecError,
    decode_header_frame_id,
    decode_imu_linear_acceleration,
    decode_imu_linear_accelerations,
)
from mbc_plant.sim_time import NS_PER_S, stamp_to_s, stamps_to_s

IMU_TYPE = "sensor_msgs/msg/Imu"
DEFAULT_IMU_TOPIC = "/glink/imu"
"""The G-Link node's acceleration topic."""
TRIAL_TOPIC = "/mbc/trial"
"""Topic of the trial descriptor (diagnostic_msgs/msg/DiagnosticStatus)."""
TRIAL_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
STATUS_STALE = 3
"""DiagnosticStatus level of the graph's trial abort."""
DESCRIPTOR_KEY = "mbc_trial"
"""custom_data key of the trial descriptor (TrialInfo.to_json())."""
LIVE_RMS_KEY = "mbc_rms_mps2"
"""custom_data key of the live analyzer's residual RMS (repr of a float, m/s²)."""
LIVE_SATURATION_KEY = "mbc_saturation_count"
"""custom_data key of the live analyzer's saturation count (decimal integer)."""

RATE_SNAP_TOLERANCE = 0.005
"""An estimated rate within 0.5 % of a G-Link rate is taken to be that rate."""

AXES: dict[str, int] = {"x": 0, "y": 1, "z": 2}
"""Imu linear_acceleration component → column; x is the bending axis."""

Axis = Literal["x", "y", "z"]
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class OfflineAnalysisError(ValueError):
    """A bag cannot be analysed as asked; the message names the bag and what to change."""


class TrialInfoError(OfflineAnalysisError):
    """A bag's trial descriptor lacks a field offline analysis needs, or it does not parse."""


# -- time (stamp_to_s, stamps_to_s and NS_PER_S are mbc_plant.sim_time's, re-exported) ---------

def s_to_stamp(t_s: float) -> tuple[int, int]:
    """(sec, nanosec) of the ROS stamp nearest to t_s (what a publisher should stamp)."""
    if not math.isfinite(t_s):
        raise OfflineAnalysisError(f"t_s = {t_s!r} cannot be a stamp: it must be finite")
    sec, nanosec = divmod(round(t_s * NS_PER_S), NS_PER_S)
    return int(sec), int(nanosec)


def parse_time_ns(text: str, *, name: str = "t_start") -> int:
    """Exact integer nanoseconds of a decimal number of seconds ('1702460000.123456789')."""
    try:
        value = decimal.Decimal(text.strip())
    except decimal.InvalidOperation:
        raise OfflineAnalysisError(f"{name} = {text!r} is not a number of seconds") from None
    if not value.is_finite():
        raise OfflineAnalysisError(f"{name} = {text!r} must be a finite number of seconds")
    return int((value * NS_PER_S).to_integral_value(rounding=decimal.ROUND_HALF_EVEN))


# -- trial descriptor ------------------------------------------------------------------------

_REQUIRED = ("arm", "family", "params", "t_m_s")
NONE_TEXT = "none"
"""A string value that stands for an absent optional field (as the graph's codec writes it)."""
_FLOATS = ("t_m_s", "t_r_s", "daq_rate_hz", "cutoff_hz")
_INTS = ("filter_order", "trial_index")
_KNOWN = frozenset(("trial_id", "params", "arm", "family", *_FLOATS, *_INTS))


def _fmt_float(x: float) -> str:
    return repr(float(x))


@dataclass(frozen=True)
class TrialInfo:
    """What offline analysis reads from a bag's trial descriptor (SI units).

    A lenient view of the graph's descriptor (mbc_plant.trial_descriptor, which has many more
    fields): only these keys are read, every other key is kept verbatim in ``extra``, and
    optional keys may be absent or ``"none"``, so bags of other tools and later descriptor
    versions still analyse. ``trial_index`` is the trial's position in its sweep (orders a
    sweep's bags as the live sweep ran them).
    """

    trial_id: str
    arm: str
    family: str
    params: Mapping[str, float]
    t_m_s: float
    t_r_s: float | None = None
    daq_rate_hz: float | None = None
    cutoff_hz: float | None = None
    filter_order: int | None = None
    trial_index: int | None = None
    extra: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.trial_id:
            raise TrialInfoError("trial_id is empty: the descriptor must name its trial")
        if not (math.isfinite(self.t_m_s) and self.t_m_s >= 0.0):
            raise TrialInfoError(f"t_m_s = {self.t_m_s!r} must be finite and ≥ 0 s")
        if self.t_r_s is not None and not (math.isfinite(self.t_r_s) and self.t_r_s > 0.0):
            raise TrialInfoError(f"t_r_s = {self.t_r_s!r} must be finite and > 0 s")
        for name in ("daq_rate_hz", "cutoff_hz"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise TrialInfoError(f"{name} = {value!r} must be finite and > 0 Hz")

    def to_mapping(self) -> dict[str, Any]:
        """JSON-ready mapping (numbers as numbers, params as an object)."""
        out: dict[str, Any] = {"trial_id": self.trial_id, "arm": self.arm,
                               "family": self.family,
                               "params": {k: float(v) for k, v in self.params.items()},
                               "t_m_s": float(self.t_m_s)}
        for name in (*_FLOATS[1:], *_INTS):
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        out.update(self.extra)
        return out

    def to_json(self) -> str:
        """The custom_data value under DESCRIPTOR_KEY."""
        return json.dumps(self.to_mapping(), allow_nan=False)

    def to_key_values(self) -> list[tuple[str, str]]:
        """(key, value) strings for DiagnosticStatus.values; the status name is trial_id."""
        pairs: list[tuple[str, str]] = []
        for key, value in self.to_mapping().items():
            if key == "trial_id":
                continue
            if key == "params":
                pairs.append((key, json.dumps(value, allow_nan=False)))
            elif isinstance(value, float):
                pairs.append((key, _fmt_float(value)))
            else:
                pairs.append((key, str(value)))
        return pairs

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "descriptor"
                     ) -> TrialInfo:
        """Parse a descriptor from typed JSON values or from strings (KeyValue/custom_data)."""
        data = {k: v for k, v in data.items() if v is not None and v != NONE_TEXT}
        missing = [k for k in ("trial_id", *_REQUIRED) if k not in data or data[k] == ""]
        if missing:
            raise TrialInfoError(f"{source}: missing field(s) {', '.join(missing)}")
        raw_params = data["params"]
        if isinstance(raw_params, str):
            try:
                raw_params = json.loads(raw_params)
            except json.JSONDecodeError as err:
                raise TrialInfoError(f"{source}: params is not JSON: {err}") from None
        if not isinstance(raw_params, Mapping):
            raise TrialInfoError(f"{source}: params must be a JSON object of numbers, "
                                 f"got {raw_params!r}")
        params = {str(k): _as_float(source, f"params.{k}", v) for k, v in raw_params.items()}
        floats = {k: _as_float(source, k, data[k]) for k in _FLOATS if k in data}
        ints = {k: _as_int(source, k, data[k]) for k in _INTS if k in data}
        extra = {str(k): str(v) for k, v in data.items() if k not in _KNOWN}
        return cls(trial_id=str(data["trial_id"]), arm=str(data["arm"]),
                   family=str(data["family"]), params=params, t_m_s=floats["t_m_s"],
                   t_r_s=floats.get("t_r_s"), daq_rate_hz=floats.get("daq_rate_hz"),
                   cutoff_hz=floats.get("cutoff_hz"), filter_order=ints.get("filter_order"),
                   trial_index=ints.get("trial_index"), extra=extra)

    @classmethod
    def from_key_values(cls, name: str, pairs: Iterable[tuple[str, str]], *,
                        source: str = TRIAL_TOPIC) -> TrialInfo:
        """Parse DiagnosticStatus name + values (later duplicates win)."""
        data: dict[str, Any] = dict(pairs)
        data.setdefault("trial_id", name)
        if name and data["trial_id"] != name:
            raise TrialInfoError(f"{source}: name {name!r} and value trial_id "
                                 f"{data['trial_id']!r} disagree")
        return cls.from_mapping(data, source=source)

    @classmethod
    def from_json(cls, text: str, *, source: str = f"custom_data[{DESCRIPTOR_KEY}]"
                  ) -> TrialInfo:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise TrialInfoError(f"{source} is not JSON: {err}") from None
        if not isinstance(data, Mapping):
            raise TrialInfoError(f"{source} must be a JSON object")
        return cls.from_mapping(data, source=source)


def _as_float(source: str, key: str, value: Any) -> float:
    if isinstance(value, bool):
        raise TrialInfoError(f"{source}: {key} = {value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TrialInfoError(f"{source}: {key} = {value!r} is not a number") from None


def _as_int(source: str, key: str, value: Any) -> int:
    number = _as_float(source, key, value)
    if not (math.isfinite(number) and number == int(number)):
        raise TrialInfoError(f"{source}: {key} = {value!r} is not an integer")
    return int(number)


def trial_status_message(descriptor: TrialInfo, *, message: str = "") -> Any:
    """The /mbc/trial DiagnosticStatus of a descriptor (level OK, hardware_id 'mbc-rig')."""
    status = DiagnosticStatus()
    status.level = DiagnosticStatus.OK
    status.name = descriptor.trial_id
    status.message = message or f"trial {descriptor.trial_id}"
    status.hardware_id = "mbc-rig"
    status.values = [KeyValue(key=k, value=v) for k, v in descriptor.to_key_values()]
    return status


def live_custom_data(descriptor: TrialInfo, *, rms_mps2: float | None,
                     saturation_count: int | None = None) -> dict[str, str]:
    """The custom_data entries the live analyzer writes into a trial's bag."""
    out = {DESCRIPTOR_KEY: descriptor.to_json()}
    if rms_mps2 is not None:
        out[LIVE_RMS_KEY] = _fmt_float(rms_mps2)
    if saturation_count is not None:
        out[LIVE_SATURATION_KEY] = str(int(saturation_count))
    return out


# -- reading a bag ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ImuSeries:
    """The samples of one Imu topic in stamp order (stamps in ns, accelerations n×3, m/s²)."""

    topic: str
    stamps_ns: IntArray
    accel_mps2: FloatArray
    frame_id: str

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])

    def times_s(self, *, t_start_ns: int = 0) -> FloatArray:
        """Sample times relative to t_start, via stamp_to_s of the relative stamps."""
        rel = self.stamps_ns - np.int64(t_start_ns)
        sec, nanosec = np.divmod(rel, NS_PER_S)
        return stamps_to_s(sec, nanosec)


def imu_topics(metadata: BagMetadata) -> list[str]:
    return [t.name for t in metadata.topics if t.type == IMU_TYPE]


def rig_topic(metadata: BagMetadata, canonical: str, type_name: str) -> str | None:
    """The bag's topic for a rig topic: its canonical name (what the analyzer records, in any
    namespace), else the one topic of that type recorded under a namespace
    (``/rig2/glink/imu``, as ``ros2 bag record`` of a namespaced rig stores it); None if
    neither (or several namespaces)."""
    names = [t.name for t in metadata.topics if t.type == type_name]
    if canonical in names:
        return canonical
    namespaced = [n for n in names if n.endswith(canonical)]
    return namespaced[0] if len(namespaced) == 1 else None


def choose_imu_topic(metadata: BagMetadata, *, topic: str | None = None,
                     bag: str = "bag") -> str:
    """The acceleration topic: `topic` if given, else /glink/imu (or the one <namespace>/glink/imu),
    else the single Imu topic."""
    names = imu_topics(metadata)
    if topic is not None:
        for info in metadata.topics:
            if info.name == topic:
                if info.type != IMU_TYPE:
                    raise OfflineAnalysisError(
                        f"{bag}: topic {topic} has type {info.type}, not {IMU_TYPE}")
                return topic
        raise OfflineAnalysisError(
            f"{bag}: no topic {topic}; its {IMU_TYPE} topics: {', '.join(names) or 'none'}")
    rig_imu = rig_topic(metadata, DEFAULT_IMU_TOPIC, IMU_TYPE)
    if rig_imu is not None:
        return rig_imu
    if len(names) == 1:
        return names[0]
    if not names:
        raise OfflineAnalysisError(
            f"{bag}: no {IMU_TYPE} topic; topics: "
            f"{', '.join(f'{t.name} ({t.type})' for t in metadata.topics) or 'none'}")
    raise OfflineAnalysisError(
        f"{bag}: several {IMU_TYPE} topics ({', '.join(names)}) and none is "
        f"{DEFAULT_IMU_TOPIC}; choose one with --topic")


def read_imu_series(bag_dir: str | os.PathLike[str], *, topic: str,
                    metadata: BagMetadata | None = None) -> ImuSeries:
    """Every message of an Imu topic, sorted by stamp (duplicates refused).

    Stamps and accelerations are read straight from the CDR bytes, as the live analyzer
    reads them (mbc_plant.rig_cdr): the same integers and float64 values as rclpy's
    deserialiser. Messages of one length are decoded as one array
    (mbc_daq.bag.read_fixed_size_messages, rig_cdr.decode_imu_linear_accelerations), others
    one by one (:func:`imu_series`). ``metadata``: the bag's parsed metadata.yaml when the
    caller has it.
    """
    bag = str(bag_dir)
    fixed = read_fixed_size_messages(bag_dir, topic=topic, metadata=metadata)
    if fixed is not None:
        try:
            stamps_ns, accel = decode_imu_linear_accelerations(fixed.payloads)
        except CdrCodecError:
            pass
        else:
            frame_id = decode_header_frame_id(bytes(fixed.payloads[0])) if len(
                stamps_ns) else ""
            return _series(topic, stamps_ns, accel, frame_id, bag=bag)
    return imu_series(iter_bag_messages(bag_dir, topics=[topic], metadata=metadata),
                      topic=topic, bag=bag)


def imu_series(messages: Iterable[BagMessage], *, topic: str, bag: str) -> ImuSeries:
    """The ImuSeries of a topic's recorded messages (in recording or log-time order),
    decoded one by one with rig_cdr.decode_imu_linear_acceleration; a message it refuses
    (e.g. big-endian CDR) is deserialised by rclpy instead."""
    stamps: list[int] = []
    rows: list[tuple[float, float, float]] = []
    frame_id = ""
    for item in messages:
        try:
            stamp_ns, x, y, z = decode_imu_linear_acceleration(item.cdr_bytes)
            frame = frame_id or decode_header_frame_id(item.cdr_bytes)
        except CdrCodecError:
            stamp_ns, x, y, z, frame = _imu_by_rclpy(item.cdr_bytes)
        stamps.append(stamp_ns)
        rows.append((x, y, z))
        frame_id = frame_id or frame
    return _series(topic, np.asarray(stamps, dtype=np.int64),
                   np.asarray(rows, dtype=np.float64).reshape(-1, 3), frame_id, bag=bag)


def _series(topic: str, stamps_ns: IntArray, accel: FloatArray, frame_id: str, *,
            bag: str) -> ImuSeries:
    """Sorted by stamp (stable: ties keep the recorded order), repeated stamps refused."""
    order = np.argsort(stamps_ns, kind="stable")
    stamps_ns, accel = stamps_ns[order], accel[order]
    if stamps_ns.size > 1:
        dup = np.flatnonzero(np.diff(stamps_ns) == 0)
        if dup.size:
            t_dup = stamp_to_s(*divmod(int(stamps_ns[dup[0]]), NS_PER_S))
            raise OfflineAnalysisError(
                f"{bag}: {dup.size} samples on {topic} repeat an earlier stamp (first at "
                f"{t_dup!r} s): sample times must be distinct")
    return ImuSeries(topic=topic, stamps_ns=stamps_ns, accel_mps2=accel, frame_id=frame_id)


def _imu_by_rclpy(data: bytes) -> tuple[int, float, float, float, str]:
    msg = deserialize_message(data, Imu)
    stamp = msg.header.stamp
    acc = msg.linear_acceleration
    return (int(stamp.sec) * NS_PER_S + int(stamp.nanosec), float(acc.x), float(acc.y),
            float(acc.z), str(msg.header.frame_id))


def _status_level(msg: Any) -> int:
    level = msg.level
    return level[0] if isinstance(level, bytes | bytearray) else int(level)


def read_descriptor(bag_dir: str | os.PathLike[str], metadata: BagMetadata
                    ) -> tuple[TrialInfo | None, str]:
    """The trial descriptor and where it came from ('/mbc/trial message', 'custom_data',
    or 'none').

    The first recorded /mbc/trial message with values is preferred (its status
    ``hardware_id`` becomes ``extra['sweep_id']`` unless the values name one); a STALE
    message on that topic is the graph's abort and makes the bag unanalysable. The fallback
    is custom_data: a JSON object under DESCRIPTOR_KEY, or the descriptor's keys themselves.
    """
    found: TrialInfo | None = None
    trial_topic = rig_topic(metadata, TRIAL_TOPIC, TRIAL_TYPE)
    if trial_topic is not None:
        for item in iter_bag_messages(bag_dir, topics=[trial_topic], metadata=metadata):
            msg = deserialize_message(item.cdr_bytes, DiagnosticStatus)
            if _status_level(msg) == STATUS_STALE:
                raise OfflineAnalysisError(
                    f"{bag_dir}: trial {msg.name} was aborted ({msg.message}): its record "
                    "is not a finished trial")
            if found is not None or not msg.values:
                continue
            pairs = [(str(kv.key), str(kv.value)) for kv in msg.values]
            if msg.hardware_id and "sweep_id" not in dict(pairs):
                pairs.append(("sweep_id", str(msg.hardware_id)))
            found = TrialInfo.from_key_values(str(msg.name), pairs,
                                              source=f"{bag_dir}: {trial_topic}")
    if found is not None:
        return found, f"{trial_topic} message"
    text = metadata.custom_data.get(DESCRIPTOR_KEY)
    if text is not None:
        return (TrialInfo.from_json(text, source=f"{bag_dir}: custom_data[{DESCRIPTOR_KEY}]"),
                "custom_data")
    if all(k in metadata.custom_data for k in ("trial_id", *_REQUIRED)):
        return (TrialInfo.from_mapping(metadata.custom_data,
                                       source=f"{bag_dir}: custom_data"), "custom_data")
    return None, "none"


# -- analysis of one bag ---------------------------------------------------------------------

@dataclass(frozen=True)
class RateEstimate:
    """Sample rate from the stamps: the median-interval estimate and the rate used."""

    estimate_hz: float
    rate_hz: float
    snapped: bool


def estimate_sample_rate(stamps_ns: npt.ArrayLike, *,
                         tolerance: float = RATE_SNAP_TOLERANCE) -> RateEstimate:
    """1 / median interval; snapped to a G-Link rate within ``tolerance`` (relative)."""
    ns = np.asarray(stamps_ns, dtype=np.int64)
    if ns.size < 2:
        raise OfflineAnalysisError(
            f"{ns.size} sample(s): at least 2 are needed to estimate the sample rate; "
            "give it another way")
    median_ns = float(np.median(np.diff(ns)))
    if median_ns <= 0.0:
        raise OfflineAnalysisError("stamps do not increase: cannot estimate the sample rate")
    estimate = NS_PER_S / median_ns
    nearest = min(GLINK_SAMPLE_RATES_HZ, key=lambda r: abs(r - estimate))
    if abs(estimate - nearest) <= tolerance * nearest:
        return RateEstimate(estimate_hz=estimate, rate_hz=nearest, snapped=True)
    return RateEstimate(estimate_hz=estimate, rate_hz=estimate, snapped=False)


def rail_count(accel_mps2: npt.ArrayLike, *, config: GLinkConfig | None = None) -> int:
    """Readings at the ADC's end codes (−FS or FS − 1 LSB): saturation seen from the data.

    The emulator counts saturation on its physical input; from a recording only the rails
    are visible, so a reading at an end code counts (noise near the rails may add a few).
    """
    cfg = config if config is not None else GLinkConfig()
    a = np.asarray(accel_mps2, dtype=np.float64)
    fs, lsb = cfg.full_scale_mps2, cfg.lsb_mps2
    top = (1 << cfg.bits) - 1
    high = a >= -fs + (top - 0.5) * lsb
    low = a <= -fs + 0.5 * lsb
    return int(np.count_nonzero(high | low))


@dataclass(frozen=True)
class OfflineOptions:
    """What the caller overrides; None = from the descriptor, else the default."""

    topic: str | None = None
    axis: Axis = "x"
    t_m_s: float | None = None
    t_r_s: float | None = None
    cutoff_hz: float | None = None
    filter_order: int | None = None
    t_start_ns: int | None = None
    """Stamp (ns) of the motion start; None = 0 (simulated time), see also start_at_first."""
    start_at_first: bool = False
    """Take the first sample's stamp as the motion start (overrides t_start_ns)."""

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise OfflineAnalysisError(f"axis = {self.axis!r} must be one of x, y, z")
        if self.t_m_s is not None and not (math.isfinite(self.t_m_s) and self.t_m_s >= 0.0):
            raise OfflineAnalysisError(f"t_m = {self.t_m_s!r} must be finite and ≥ 0 s")
        if self.t_r_s is not None and not (math.isfinite(self.t_r_s) and self.t_r_s > 0.0):
            raise OfflineAnalysisError(f"t_r = {self.t_r_s!r} must be finite and > 0 s")
        if self.cutoff_hz is not None and not (math.isfinite(self.cutoff_hz)
                                               and self.cutoff_hz > 0.0):
            raise OfflineAnalysisError(f"cutoff = {self.cutoff_hz!r} must be finite and > 0 Hz")
        if self.filter_order is not None and not 1 <= self.filter_order <= 8:
            raise OfflineAnalysisError(f"order = {self.filter_order!r} must be in [1, 8]")


@dataclass(frozen=True)
class BagAnalysis:
    """One bag's recomputed residual RMS and everything it was computed from."""

    bag: str
    descriptor: TrialInfo | None
    descriptor_source: str
    topic: str
    axis: str
    n_samples: int
    sample_rate_hz: float
    sample_rate_source: str
    """'descriptor', 'stamps (snapped)' or 'stamps'."""
    sample_rate_estimate_hz: float | None
    t_start_ns: int
    t_m_s: float
    t_m_source: str
    t_r_s: float
    t_r_source: str
    cutoff_hz: float
    filter_order: int
    residual: ResidualRms
    rail_count: int
    live_rms_mps2: float | None
    live_saturation_count: int | None

    @property
    def trial_id(self) -> str:
        return self.descriptor.trial_id if self.descriptor is not None else Path(self.bag).name

    @property
    def rms_mps2(self) -> float:
        return self.residual.rms_mps2

    @property
    def live_match(self) -> bool | None:
        """True when the live RMS in the bag equals the recomputed one exactly."""
        return None if self.live_rms_mps2 is None else self.live_rms_mps2 == self.rms_mps2

    def sample_rate_text(self) -> str:
        rate = f"{self.sample_rate_hz:g} Hz"
        if self.sample_rate_source == "descriptor":
            return f"{rate} (from the trial descriptor)"
        assert self.sample_rate_estimate_hz is not None
        est = f"{self.sample_rate_estimate_hz:.6g} Hz"
        if self.sample_rate_source == "stamps (snapped)":
            return (f"{rate} (estimated from the stamps: median interval gives {est}, "
                    f"snapped to the G-Link rate)")
        return (f"{est} (estimated from the stamps; not within "
                f"{RATE_SNAP_TOLERANCE:.1%} of a G-Link rate, used as is)")

    def measurement(self) -> TrialMeasurement | None:
        """The TrialLike row for reduction_table (None without a descriptor)."""
        d = self.descriptor
        if d is None:
            return None
        return TrialMeasurement(trial_id=d.trial_id, arm=d.arm, family=d.family,
                                params=dict(d.params), rms_mps2=self.rms_mps2,
                                saturation_count=self.rail_count)

    def to_dict(self) -> dict[str, Any]:
        d = self.descriptor
        r = self.residual
        return {
            "bag": self.bag, "trial_id": self.trial_id,
            "arm": None if d is None else d.arm, "family": None if d is None else d.family,
            "params": None if d is None else dict(d.params),
            "descriptor_source": self.descriptor_source, "topic": self.topic,
            "axis": self.axis, "n_samples": self.n_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "sample_rate_source": self.sample_rate_source,
            "sample_rate_estimate_hz": self.sample_rate_estimate_hz,
            "t_start_ns": self.t_start_ns,
            "t_m_s": self.t_m_s, "t_m_source": self.t_m_source,
            "t_r_s": self.t_r_s, "t_r_source": self.t_r_source,
            "cutoff_hz": self.cutoff_hz, "filter_order": self.filter_order,
            "rms_mps2": r.rms_mps2, "n_record": r.n_record, "n_window": r.n_window,
            "window_first_s": r.window_first_s, "window_last_s": r.window_last_s,
            "rail_count": self.rail_count,
            "live_rms_mps2": self.live_rms_mps2, "live_match": self.live_match,
            "live_saturation_count": self.live_saturation_count,
        }


def _pick(option: Any, from_descriptor: Any, default: Any) -> tuple[Any, str]:
    if option is not None:
        return option, "option"
    if from_descriptor is not None:
        return from_descriptor, "descriptor"
    return default, "default"


def _optional_float(text: str | None, *, bag: str, key: str) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        raise OfflineAnalysisError(f"{bag}: custom_data[{key}] = {text!r} is not a number"
                                   ) from None


def analyze_bag(bag_dir: str | os.PathLike[str], *,
                options: OfflineOptions | None = None,
                metadata: BagMetadata | None = None) -> BagAnalysis:
    """Recompute one bag's residual RMS (raises OfflineAnalysisError/BagError, actionable).

    ``metadata``: the bag's parsed metadata.yaml when the caller has read it."""
    opts = options if options is not None else OfflineOptions()
    bag = str(bag_dir)
    metadata = _complete_bag_metadata(bag_dir, metadata)
    topic = choose_imu_topic(metadata, topic=opts.topic, bag=bag)
    descriptor, descriptor_source = read_descriptor(bag_dir, metadata)
    series = read_imu_series(bag_dir, topic=topic, metadata=metadata)
    if len(series) == 0:
        raise OfflineAnalysisError(f"{bag}: topic {topic} holds no messages")

    if opts.t_m_s is not None:
        t_m_s, t_m_source = opts.t_m_s, "option"
    elif descriptor is not None:
        t_m_s, t_m_source = descriptor.t_m_s, "descriptor"
    else:
        raise OfflineAnalysisError(
            f"{bag}: no trial descriptor ({TRIAL_TOPIC} message or custom_data "
            f"'{DESCRIPTOR_KEY}'), so t_m is unknown: give it with --t-m")
    t_r_s, t_r_source = _pick(opts.t_r_s, None if descriptor is None else descriptor.t_r_s,
                              DEFAULT_RESIDUAL_TIME_S)
    cutoff_hz, _ = _pick(opts.cutoff_hz, None if descriptor is None else descriptor.cutoff_hz,
                         POSTPROCESS_CUTOFF_HZ)
    order, _ = _pick(opts.filter_order,
                     None if descriptor is None else descriptor.filter_order, POSTPROCESS_ORDER)

    estimate: RateEstimate | None = None
    if descriptor is not None and descriptor.daq_rate_hz is not None:
        rate_hz, rate_source = descriptor.daq_rate_hz, "descriptor"
    else:
        estimate = estimate_sample_rate(series.stamps_ns)
        rate_hz = estimate.rate_hz
        rate_source = "stamps (snapped)" if estimate.snapped else "stamps"

    if opts.start_at_first:
        t_start_ns = int(series.stamps_ns[0])
    else:
        t_start_ns = 0 if opts.t_start_ns is None else opts.t_start_ns
    t_s = series.times_s(t_start_ns=t_start_ns)
    column = series.accel_mps2[:, AXES[opts.axis]]
    try:
        residual = residual_rms(t_s, column, t_m_s=t_m_s, sample_rate_hz=rate_hz,
                                t_r_s=t_r_s, cutoff_hz=cutoff_hz, order=order)
    except (AnalysisError, FilterConfigError) as err:
        raise OfflineAnalysisError(f"{bag}: {err}") from None

    live_sat_text = metadata.custom_data.get(LIVE_SATURATION_KEY)
    try:
        live_sat = None if live_sat_text is None else int(live_sat_text)
    except ValueError:
        raise OfflineAnalysisError(f"{bag}: custom_data[{LIVE_SATURATION_KEY}] = "
                                   f"{live_sat_text!r} is not an integer") from None
    return BagAnalysis(
        bag=bag, descriptor=descriptor, descriptor_source=descriptor_source, topic=topic,
        axis=opts.axis, n_samples=len(series), sample_rate_hz=float(rate_hz),
        sample_rate_source=rate_source,
        sample_rate_estimate_hz=None if estimate is None else estimate.estimate_hz,
        t_start_ns=t_start_ns, t_m_s=float(t_m_s), t_m_source=t_m_source,
        t_r_s=float(t_r_s), t_r_source=t_r_source, cutoff_hz=float(cutoff_hz),
        filter_order=int(order), residual=residual, rail_count=rail_count(column),
        live_rms_mps2=_optional_float(metadata.custom_data.get(LIVE_RMS_KEY), bag=bag,
                                      key=LIVE_RMS_KEY),
        live_saturation_count=live_sat)


def _complete_bag_metadata(bag_dir: str | os.PathLike[str],
                           metadata: BagMetadata | None) -> BagMetadata:
    """The metadata.yaml of a complete bag (parsed once); OfflineAnalysisError otherwise."""
    meta_path = Path(bag_dir) / METADATA_FILENAME
    if metadata is None and meta_path.is_file():
        try:
            metadata = read_bag_metadata(bag_dir)
        except (BagError, OSError, UnicodeDecodeError):
            metadata = None  # check_bag says why, in its words
    status = check_bag(bag_dir, metadata=metadata)
    if not status:
        raise OfflineAnalysisError(f"{bag_dir}: incomplete bag: {status.reason}")
    assert metadata is not None
    return metadata


# -- sweeps ----------------------------------------------------------------------------------

def find_bags(root: str | os.PathLike[str]) -> list[Path]:
    """`root` itself if it is a bag, else every bag below it (symlinks such as `latest`
    are not followed, so a sweep is never counted twice), sorted by path."""
    base = Path(root)
    if not base.exists():
        raise OfflineAnalysisError(f"{base} does not exist")
    base = base.resolve()
    if is_bag_dir(base):
        return [base]
    if not base.is_dir():
        raise OfflineAnalysisError(f"{base} is neither a bag directory nor a sweep directory")
    found: list[Path] = []
    for dirpath, dirnames, _ in os.walk(base, followlinks=False):
        here = Path(dirpath)
        if here != base and is_bag_dir(here):
            found.append(here)
            dirnames.clear()
            continue
        dirnames.sort()
    return sorted(found)


@dataclass(frozen=True)
class BagProblem:
    """A bag that could not be analysed, and why."""

    bag: str
    reason: str


@dataclass(frozen=True)
class SweepAnalysis:
    """Every bag below a directory: results (trial order), problems, per-arm reductions."""

    root: str
    analyses: tuple[BagAnalysis, ...]
    problems: tuple[BagProblem, ...]
    report: ReductionReport

    @property
    def described(self) -> tuple[BagAnalysis, ...]:
        return tuple(a for a in self.analyses if a.descriptor is not None)

    @property
    def undescribed(self) -> tuple[BagAnalysis, ...]:
        return tuple(a for a in self.analyses if a.descriptor is None)


def _trial_order(a: BagAnalysis) -> tuple[int, int, str]:
    index = None if a.descriptor is None else a.descriptor.trial_index
    return (0, index, a.bag) if index is not None else (1, 0, a.bag)


class DuplicateTrialError(OfflineAnalysisError):
    """Bags below one root record the same trial id (two sweeps under one directory)."""


ProgressCallback = Callable[[int, int, str], None]
"""``progress(done, total, current)`` after each analysed bag (current: its directory name)."""


def default_jobs() -> int:
    """Worker processes of a sweep analysis by default: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def metadata_trial_id(metadata: BagMetadata) -> str | None:
    """The trial id a bag's metadata.yaml records (custom_data: the descriptor JSON under
    DESCRIPTOR_KEY, or a flat ``trial_id``), None if it records none or not readably. The
    live analyzer writes it into every graph bag; the analysis itself still takes the id
    from the /mbc/trial message first (:func:`read_descriptor`)."""
    text = metadata.custom_data.get(DESCRIPTOR_KEY)
    if text is not None:
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            return None
        trial_id = data.get("trial_id") if isinstance(data, Mapping) else None
        return str(trial_id) if trial_id else None
    return metadata.custom_data.get("trial_id") or None


def _refuse_duplicates(bags_by_id: Mapping[str, Sequence[str]]) -> None:
    duplicates = {tid: bags for tid, bags in bags_by_id.items() if len(bags) > 1}
    if not duplicates:
        return
    shown = sorted(duplicates.items())
    lines = [f"  {tid}: {', '.join(bags)}" for tid, bags in shown[:10]]
    if len(shown) > 10:
        lines.append(f"  … and {len(shown) - 10} more")
    raise DuplicateTrialError(
        f"{len(duplicates)} trial id(s) recorded by more than one bag (two sweeps under one "
        "directory?); analyse one sweep directory at a time:\n" + "\n".join(lines))


def read_sweep_metadata(paths: Sequence[Path]) -> dict[Path, BagMetadata]:
    """Each bag's parsed metadata.yaml, for the bags whose metadata.yaml is readable (the
    others are left to analyze_bag, which says what is wrong with them)."""
    out: dict[Path, BagMetadata] = {}
    for path in paths:
        if (path / METADATA_FILENAME).is_file():
            try:
                out[path] = read_bag_metadata(path)
            except (BagError, OSError, UnicodeDecodeError):
                continue
    return out


def check_unique_trial_ids(metadata: Mapping[Path, BagMetadata]) -> None:
    """DuplicateTrialError naming every trial id that more than one bag's metadata.yaml
    records, with those bags' paths; reads no MCAP file."""
    bags_by_id: dict[str, list[str]] = {}
    for path, meta in metadata.items():
        trial_id = metadata_trial_id(meta)
        if trial_id is not None:
            bags_by_id.setdefault(trial_id, []).append(str(path))
    _refuse_duplicates(bags_by_id)


def _analyze_or_problem(path: Path, options: OfflineOptions | None,
                        metadata: BagMetadata | None) -> BagAnalysis | BagProblem:
    try:
        return analyze_bag(path, options=options, metadata=metadata)
    except (OfflineAnalysisError, BagError) as err:
        return BagProblem(bag=str(path), reason=str(err))
    except Exception as err:  # one unreadable bag must not hide the others' results
        return BagProblem(bag=str(path), reason=f"{path}: {type(err).__name__}: {err}")


def _analyze_all(paths: Sequence[Path], metadata: Mapping[Path, BagMetadata],
                 options: OfflineOptions | None, *, jobs: int,
                 progress: ProgressCallback | None) -> list[BagAnalysis | BagProblem]:
    """analyze_bag of every path, in this process or in `jobs` worker processes (forked:
    they start with this process's modules loaded); results in the order of `paths`."""
    total = len(paths)
    results: dict[int, BagAnalysis | BagProblem] = {}
    if jobs <= 1 or total <= 1:
        for i, path in enumerate(paths):
            results[i] = _analyze_or_problem(path, options, metadata.get(path))
            if progress is not None:
                progress(i + 1, total, path.name)
        return [results[i] for i in range(total)]
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    try:
        with ProcessPoolExecutor(max_workers=min(jobs, total), mp_context=context) as pool:
            futures = {pool.submit(_analyze_or_problem, path, options, metadata.get(path)): i
                       for i, path in enumerate(paths)}
            for done, future in enumerate(as_completed(futures), start=1):
                i = futures[future]
                results[i] = future.result()
                if progress is not None:
                    progress(done, total, paths[i].name)
    except BrokenProcessPool as err:
        raise OfflineAnalysisError(
            f"an analysis worker process died ({err}); analyse in this process with "
            "--jobs 1") from None
    return [results[i] for i in range(total)]


def analyze_sweep(root: str | os.PathLike[str], *, options: OfflineOptions | None = None,
                  bags: Sequence[Path] | None = None, jobs: int = 1,
                  progress: ProgressCallback | None = None) -> SweepAnalysis:
    """Analyse every bag below root; per-arm references and reductions from their results.

    A bag that cannot be analysed becomes a BagProblem and the others go on. Two bags of
    the same trial id (e.g. two sweeps under one root) are a DuplicateTrialError: refused
    from the bags' metadata.yaml before any MCAP file is read, and again after the analysis
    for ids that only the /mbc/trial messages record. ``jobs`` > 1 analyses the bags in that
    many worker processes (the same results, in the same order); ``progress`` is called
    after each bag.
    """
    if jobs < 1:
        raise OfflineAnalysisError(f"jobs = {jobs} must be ≥ 1")
    paths = find_bags(root) if bags is None else list(bags)
    metadata = read_sweep_metadata(paths)
    check_unique_trial_ids(metadata)
    analyses: list[BagAnalysis] = []
    problems: list[BagProblem] = []
    for result in _analyze_all(paths, metadata, options, jobs=jobs, progress=progress):
        if isinstance(result, BagProblem):
            problems.append(result)
        else:
            analyses.append(result)
    analyses.sort(key=_trial_order)
    bags_by_id: dict[str, list[str]] = {}
    for a in analyses:
        if a.descriptor is not None:
            bags_by_id.setdefault(a.trial_id, []).append(a.bag)
    _refuse_duplicates(bags_by_id)
    measurements = [m for m in (a.measurement() for a in analyses) if m is not None]
    return SweepAnalysis(root=str(root), analyses=tuple(analyses), problems=tuple(problems),
                         report=reduction_table(measurements))


__all__ = [
    "AXES",
    "DEFAULT_IMU_TOPIC",
    "DESCRIPTOR_KEY",
    "IMU_TYPE",
    "LIVE_RMS_KEY",
    "LIVE_SATURATION_KEY",
    "NS_PER_S",
    "RATE_SNAP_TOLERANCE",
    "TRIAL_TOPIC",
    "TRIAL_TYPE",
    "BagAnalysis",
    "BagProblem",
    "DuplicateTrialError",
    "ImuSeries",
    "OfflineAnalysisError",
    "OfflineOptions",
    "ProgressCallback",
    "RateEstimate",
    "SweepAnalysis",
    "TrialInfo",
    "TrialInfoError",
    "analyze_bag",
    "analyze_sweep",
    "check_unique_trial_ids",
    "choose_imu_topic",
    "default_jobs",
    "estimate_sample_rate",
    "find_bags",
    "imu_series",
    "imu_topics",
    "is_bag_dir",
    "live_custom_data",
    "metadata_trial_id",
    "parse_time_ns",
    "rail_count",
    "read_descriptor",
    "read_imu_series",
    "read_sweep_metadata",
    "rig_topic",
    "s_to_stamp",
    "stamp_to_s",
    "stamps_to_s",
    "trial_status_message",
]
