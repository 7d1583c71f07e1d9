"""The rig's per-tick messages as CDR bytes, without building Python message objects.

A rig node publishes ~7 messages and receives ~9 per control tick. With rclpy, turning a
Python message object into CDR (publish) and back (a typed subscription) costs several times
what the middleware itself spends moving the bytes (benchmarks/floor.py measures both), so the
per-tick streams are published as serialized bytes (``Publisher.publish(bytes)``) and taken raw
(``create_subscription(..., raw=True)``). On the wire nothing changes: the same message types,
the same bytes rclpy's serializer writes.

Encoders patch a template serialized once by rclpy itself, its alignment padding zeroed (rclpy
leaves padding uninitialised): only the stamp and the numbers of a tick are written into it.
Each encoder checks itself at construction against ``rclpy.serialization.serialize_message``
with probe values, so a layout mistake fails loudly and at once, never as a silently different
bag. Decoders read the few fields a node needs
straight from the bytes (little-endian CDR, any frame_id, trailing DDS padding ignored).

CDR (XCDR1, as rmw_fastrtps writes it): a 4-byte encapsulation header, then the fields in
order, each aligned to its own size relative to the end of that header.
"""

from __future__ import annotations

import copy
import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, TimeReference

from mbc_plant import rig_topics as rt
from mbc_plant.sim_time import NS_PER_S

ENCAPSULATION_BYTES = 4
_CDR_LE = b"\x00\x01"


class CdrCodecError(ValueError):
    """Bytes that are not the expected serialized message, or an encoder that disagrees with
    rclpy's serializer."""


class _Cursor:
    """Offsets of fields in a CDR payload, as buffer offsets (encapsulation included)."""

    def __init__(self) -> None:
        self.offset = 0  # relative to the end of the encapsulation header
        self.padding: list[tuple[int, int]] = []  # buffer ranges of alignment padding

    def field(self, size: int, *, count: int = 1) -> int:
        """Align to ``size``, reserve ``count`` items; the buffer offset of the first."""
        aligned = -(-self.offset // size) * size
        if aligned > self.offset:
            self.padding.append((self.offset + ENCAPSULATION_BYTES,
                                 aligned + ENCAPSULATION_BYTES))
        self.offset = aligned
        at = self.offset
        self.offset += size * count
        return at + ENCAPSULATION_BYTES

    def string(self, text: str) -> None:
        self.field(4)
        self.offset += len(text.encode()) + 1

    def header(self, frame_id: str) -> int:
        """std_msgs/Header: the stamp's buffer offset."""
        stamp = self.field(4, count=2)
        self.string(frame_id)
        return stamp


_STAMP = struct.Struct("<iI")
_Slot = tuple[int, struct.Struct]


class CdrEncoder:
    """One message type with fixed strings and covariances: ``encode(*values)`` → bytes.

    ``values`` are the stamp (sec, nanosec) followed by the numbers of ``slots`` in order.
    """

    def __init__(self, template: Any, *, slots: Sequence[_Slot],
                 setters: Sequence[Callable[[Any, Any], None]],
                 padding: Sequence[tuple[int, int]] = (), size: int | None = None) -> None:
        self._padding = tuple(padding)
        self._size = size
        self._template = self.canonical(serialize_message(template))
        self._slots = tuple(slots)
        self._widths = tuple(len(s.unpack(bytes(s.size))) for _, s in self._slots)
        self.encode: Callable[..., bytes] = self._build_encode()
        """The serialized message with these values (stamp sec, nanosec, then the slots')."""
        self._self_check(template, setters)

    def _build_encode(self) -> Callable[..., bytes]:
        # Unrolled per layout: the generic loop over slots costs more than the packing.
        template = self._template
        (at0, p0), *rest = self._slots
        pack0 = p0.pack_into
        if len(rest) == 0:
            def encode0(sec: int, nanosec: int) -> bytes:
                buf = bytearray(template)
                pack0(buf, at0, sec, nanosec)
                return bytes(buf)
            return encode0
        if len(rest) == 1:
            at1, pack1 = rest[0][0], rest[0][1].pack_into

            def encode1(sec: int, nanosec: int, *values: Any) -> bytes:
                buf = bytearray(template)
                pack0(buf, at0, sec, nanosec)
                pack1(buf, at1, *values)
                return bytes(buf)
            return encode1
        packs = tuple((at, p.pack_into) for at, p in rest)
        if all(w == 1 for w in self._widths[1:]):
            def encode_scalars(sec: int, nanosec: int, *values: Any) -> bytes:
                buf = bytearray(template)
                pack0(buf, at0, sec, nanosec)
                for (at, pack), value in zip(packs, values, strict=True):
                    pack(buf, at, value)
                return bytes(buf)
            return encode_scalars
        raise CdrCodecError("CdrEncoder supports one multi-value slot after the stamp, or "
                            "single-value slots")

    def canonical(self, data: bytes) -> bytes:
        """``data`` (this message type, serialized by rclpy) with its alignment padding zeroed
        and cut to the message's ``size``.

        rclpy's serializer leaves padding uninitialised (whatever its buffer held, which can
        differ between processes), and for some messages (a JointState whose last sequence is
        empty) it returns bytes beyond the message's end; the encoder writes zeros and stops
        where the message ends, so the same values always give the same bytes."""
        buf = bytearray(data if self._size is None else data[:self._size])
        for start, end in self._padding:
            buf[start:end] = bytes(end - start)
        return bytes(buf)

    def _self_check(self, template: Any, setters: Sequence[Callable[[Any, Any], None]]) -> None:
        probe: list[Any] = []
        for _, packer in self._slots:
            for zero in packer.unpack(bytes(packer.size)):  # int or float, per format code
                probe.append(0.1 + 1.5 * len(probe) if isinstance(zero, float) else 7 + len(probe))
        if len(setters) != len(probe):
            raise CdrCodecError(f"{type(template).__name__} encoder: {len(setters)} setters "
                                f"for {len(probe)} values")
        msg = copy.deepcopy(template)
        for setter, value in zip(setters, probe, strict=True):
            setter(msg, value)
        expected = self.canonical(serialize_message(msg))
        try:
            got = self.encode(*probe)
        except struct.error as err:
            got = f"{err}".encode()
        if got != expected:
            raise CdrCodecError(
                f"{type(template).__name__} encoder disagrees with rclpy's serializer "
                f"(got {got.hex()}, expected {expected.hex()}): fix its layout in rig_cdr.py")


def _set(path: str) -> Callable[[Any, Any], None]:
    """A setter of a dotted field path; ``name[0]`` sets a one-element sequence."""
    *parents, leaf = path.split(".")

    def setter(msg: Any, value: Any) -> None:
        obj = msg
        for part in parents:
            obj = getattr(obj, part)
        if leaf.endswith("[0]"):
            setattr(obj, leaf[:-3], [float(value)])
        else:
            setattr(obj, leaf, value)
    return setter


_STAMP_SETTERS = (_set("header.stamp.sec"), _set("header.stamp.nanosec"))
_D1 = struct.Struct("<d")
_D3 = struct.Struct("<3d")
_D6 = struct.Struct("<6d")


def clock_encoder() -> CdrEncoder:
    """rosgraph_msgs/Clock: encode(sec, nanosec)."""
    c = _Cursor()
    stamp = c.field(4, count=2)
    return CdrEncoder(Clock(), slots=[(stamp, _STAMP)], size=c.offset + ENCAPSULATION_BYTES,
                      setters=[_set("clock.sec"), _set("clock.nanosec")])


def speed_command_encoder(*, frame_id: str = rt.COMMAND_FRAME) -> CdrEncoder:
    """geometry_msgs/Vector3Stamped: encode(sec, nanosec, x, y, z)."""
    msg = Vector3Stamped()
    msg.header.frame_id = frame_id
    c = _Cursor()
    stamp = c.header(frame_id)
    vector = c.field(8, count=3)
    return CdrEncoder(msg, slots=[(stamp, _STAMP), (vector, _D3)], padding=c.padding,
                      size=c.offset + ENCAPSULATION_BYTES,
                      setters=[*_STAMP_SETTERS, _set("vector.x"), _set("vector.y"),
                               _set("vector.z")])


def joint_state_encoder(*, joint_name: str = rt.JOINT_NAME,
                        fields: Sequence[str] = ("position", "velocity", "effort")
                        ) -> CdrEncoder:
    """sensor_msgs/JointState of one joint, ``fields`` one value each and the other
    sequences empty: encode(sec, nanosec, *one value per field, in JointState's order)."""
    order = ("position", "velocity", "effort")
    unknown = set(fields) - set(order)
    if unknown or not fields:
        raise CdrCodecError(f"fields = {tuple(fields)!r}: each must be one of {order}")
    msg = JointState(name=[joint_name], **{name: [0.0] for name in fields})
    c = _Cursor()
    stamp = c.header("")
    c.field(4)  # name: sequence length
    c.string(joint_name)
    slots: list[_Slot] = [(stamp, _STAMP)]
    for name in order:
        c.field(4)  # sequence length
        if name in fields:
            slots.append((c.field(8), _D1))
    return CdrEncoder(msg, slots=slots, padding=c.padding,
                      size=c.offset + ENCAPSULATION_BYTES,
                      setters=[*_STAMP_SETTERS, *(_set(f"{name}[0]") for name in order
                                                  if name in fields)])


def sensor_truth_encoder(*, frame_id: str = rt.GLINK_FRAME) -> CdrEncoder:
    """geometry_msgs/AccelStamped: encode(sec, nanosec, lin x, y, z, ang x, y, z)."""
    msg = AccelStamped()
    msg.header.frame_id = frame_id
    c = _Cursor()
    stamp = c.header(frame_id)
    paths = [f"accel.{part}.{axis}" for part in ("linear", "angular") for axis in "xyz"]
    accel = c.field(8, count=6)
    return CdrEncoder(msg, slots=[(stamp, _STAMP), (accel, _D6)], padding=c.padding,
                      size=c.offset + ENCAPSULATION_BYTES,
                      setters=[*_STAMP_SETTERS, *(_set(p) for p in paths)])


def imu_encoder(template: Imu) -> CdrEncoder:
    """sensor_msgs/Imu with the template's frame, orientation, angular velocity and
    covariances: encode(sec, nanosec, linear_acceleration x, y, z)."""
    c = _Cursor()
    stamp = c.header(template.header.frame_id)
    c.field(8, count=4 + 9 + 3 + 9)  # orientation, its covariance, angular velocity, its cov.
    linear = c.field(8, count=3)
    c.field(8, count=9)  # linear acceleration covariance
    return CdrEncoder(template, slots=[(stamp, _STAMP), (linear, _D3)], padding=c.padding,
                      size=c.offset + ENCAPSULATION_BYTES,
                      setters=[*_STAMP_SETTERS, *(_set(f"linear_acceleration.{a}")
                                                  for a in "xyz")])


def time_reference_encoder(*, frame_id: str = rt.GLINK_FRAME,
                           source: str = rt.TIME_REFERENCE_SOURCE) -> CdrEncoder:
    """sensor_msgs/TimeReference: encode(sec, nanosec, time_ref sec, time_ref nanosec)."""
    msg = TimeReference(source=source)
    msg.header.frame_id = frame_id
    c = _Cursor()
    stamp = c.header(frame_id)
    time_ref = c.field(4, count=2)
    c.string(source)
    return CdrEncoder(msg, slots=[(stamp, _STAMP), (time_ref, _STAMP)], padding=c.padding,
                      size=c.offset + ENCAPSULATION_BYTES,
                      setters=[*_STAMP_SETTERS, _set("time_ref.sec"), _set("time_ref.nanosec")])


def diagnostic_status_cdr(status: DiagnosticStatus) -> bytes:
    """rclpy's bytes of a diagnostic_msgs/DiagnosticStatus with the alignment padding zeroed
    (the rig's recorded once-per-trial messages: descriptor, G-Link progress, plant status)."""
    texts = [status.name, status.message, status.hardware_id,
             *(t for pair in status.values for t in (pair.key, pair.value))]
    if any("\x00" in text for text in texts):
        raise CdrCodecError("a DiagnosticStatus string contains NUL, which a ROS string "
                            "cannot hold (the serializer would cut it there)")
    data = bytearray(serialize_message(status))
    c = _Cursor()
    c.field(1)  # level (octet)
    for text in (status.name, status.message, status.hardware_id):
        c.string(text)
    c.field(4)  # values: sequence length
    for pair in status.values:
        c.string(pair.key)
        c.string(pair.value)
    if c.offset + ENCAPSULATION_BYTES != len(data):
        raise CdrCodecError(f"DiagnosticStatus layout walked {c.offset + ENCAPSULATION_BYTES} "
                            f"bytes of rclpy's {len(data)}: fix diagnostic_status_cdr")
    for start, end in c.padding:
        data[start:end] = bytes(end - start)
    return bytes(data)


# -- decoding ---------------------------------------------------------------------------------

def _order(data: bytes) -> str:
    head = bytes(data[:2])
    if head != _CDR_LE:
        raise CdrCodecError(f"CDR encapsulation {head.hex()} is not 0001 (little endian, what "
                            "rmw_fastrtps writes on this machine)")
    return "<"


def _after_header(data: bytes, order: str) -> tuple[int, int]:
    """(stamp in ns, payload offset after the header) of a message starting with a Header."""
    if len(data) < 16:
        raise CdrCodecError(f"serialized message of {len(data)} bytes is too short for a "
                            "std_msgs/Header")
    sec, nanosec, frame_len = struct.unpack_from(order + "iII", data, 4)
    return sec * NS_PER_S + nanosec, 12 + frame_len  # payload: 8 (stamp) + 4 + string


def _doubles_after_header(data: bytes, count: int) -> tuple[int, tuple[float, ...]]:
    order = _order(data)
    stamp_ns, end = _after_header(data, order)
    at = -(-end // 8) * 8 + ENCAPSULATION_BYTES
    if len(data) < at + 8 * count:
        raise CdrCodecError(f"serialized message of {len(data)} bytes is too short for "
                            f"{count} float64 after its header (need {at + 8 * count})")
    return stamp_ns, struct.unpack_from(f"{order}{count}d", data, at)


def decode_vector3_stamped(data: bytes) -> tuple[int, float, float, float]:
    """geometry_msgs/Vector3Stamped: (stamp ns, x, y, z)."""
    stamp_ns, (x, y, z) = _doubles_after_header(data, 3)
    return stamp_ns, x, y, z


def decode_accel_stamped(data: bytes) -> tuple[int, tuple[float, ...]]:
    """geometry_msgs/AccelStamped: (stamp ns, (linear x, y, z, angular x, y, z))."""
    return _doubles_after_header(data, 6)


def decode_imu_linear_acceleration(data: bytes) -> tuple[int, float, float, float]:
    """sensor_msgs/Imu: (stamp ns, linear_acceleration x, y, z)."""
    stamp_ns, values = _doubles_after_header(data, 4 + 9 + 3 + 9 + 3)
    return stamp_ns, values[-3], values[-2], values[-1]


def decode_imu_linear_accelerations(rows: npt.NDArray[np.uint8]
                                    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """:func:`decode_imu_linear_acceleration` of n messages at once, ``rows`` (n × L) holding
    their bytes, all with the same frame_id length: (stamps ns, n × 3 accelerations), the
    same integers and float64 bits. CdrCodecError if the rows do not share that layout."""
    n, width = rows.shape
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3), dtype=np.float64)
    first = bytes(rows[0])
    order = _order(first)
    _, end = _after_header(first, order)
    at = -(-end // 8) * 8 + ENCAPSULATION_BYTES + 8 * (4 + 9 + 3 + 9)
    if width < at + 24:
        raise CdrCodecError(f"serialized messages of {width} bytes are too short for an Imu")
    if (np.any(rows[:, :2] != np.frombuffer(_CDR_LE, dtype=np.uint8))
            or np.any(rows[:, 12:16] != rows[0, 12:16])):
        raise CdrCodecError("the messages differ in encapsulation or frame_id length")
    sec = rows[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
    nanosec = rows[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
    accel: npt.NDArray[np.float64] = rows[:, at:at + 24].copy().view("<f8")
    return sec * NS_PER_S + nanosec, accel


def decode_header_frame_id(data: bytes) -> str:
    """The std_msgs/Header frame_id of a message that starts with a Header."""
    order = _order(data)
    _, end = _after_header(data, order)
    if len(data) < end + ENCAPSULATION_BYTES or end < 13:
        raise CdrCodecError(f"serialized message of {len(data)} bytes is too short for its "
                            "header's frame_id")
    return bytes(data[16:end + ENCAPSULATION_BYTES - 1]).decode()


def decode_joint_state(data: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...],
                                             tuple[float, ...]]:
    """sensor_msgs/JointState: (stamp ns, position, velocity, effort); names are skipped."""
    order = _order(data)
    stamp_ns, at = _after_header(data, order)
    u32 = struct.Struct(order + "I")

    def count(at: int) -> tuple[int, int]:
        at = -(-at // 4) * 4
        if len(data) < at + 4 + ENCAPSULATION_BYTES:
            raise CdrCodecError(f"serialized JointState of {len(data)} bytes is cut short")
        return u32.unpack_from(data, at + ENCAPSULATION_BYTES)[0], at + 4

    n_names, at = count(at)
    for _ in range(n_names):
        length, at = count(at)
        at += length
    sequences = []
    for _ in range(3):
        n, at = count(at)
        if n:
            at = -(-at // 8) * 8
            if len(data) < at + 8 * n + ENCAPSULATION_BYTES:
                raise CdrCodecError(f"serialized JointState of {len(data)} bytes is too "
                                    f"short for {n} float64")
            sequences.append(struct.unpack_from(f"{order}{n}d", data,
                                                at + ENCAPSULATION_BYTES))
            at += 8 * n
        else:
            sequences.append(())
    return stamp_ns, sequences[0], sequences[1], sequences[2]


__all__ = [
    "CdrCodecError",
    "CdrEncoder",
    "clock_encoder",
    "decode_accel_stamped",
    "decode_header_frame_id",
    "decode_imu_linear_acceleration",
    "decode_imu_linear_accelerations",
    "decode_joint_state",
    "decode_vector3_stamped",
    "diagnostic_status_cdr",
    "imu_encoder",
    "joint_state_encoder",
    "sensor_truth_encoder",
    "speed_command_encoder",
    "time_reference_encoder",
]
