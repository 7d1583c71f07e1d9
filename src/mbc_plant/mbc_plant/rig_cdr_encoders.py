"""The rig's per-tick messages as CDR bytes, without building Python message objects.

A rig node publishes ~7 messages per control tick. With rclpy, turning a Python message object
into CDR costs several times what the middleware itself spends moving the bytes
(benchmarks/floor.py measures both), so the per-tick streams are published as serialized bytes
(``Publisher.publish(bytes)``). On the wire nothing changes: the same message types, the same
bytes rclpy's serializer writes. Reading them back is mbc_plant.rig_cdr (no ROS import).

Encoders patch a template serialized once by rclpy itself, its alignment padding zeroed (rclpy
leaves padding uninitialised): only the stamp and the numbers of a tick are written into it.
Each encoder checks itself at construction against ``rclpy.serialization.serialize_message``
with probe values, so a layout mistake fails loudly and at once, never as a silently different
bag. :func:`diagnostic_status_cdr` gives the once-per-trial DiagnosticStatus reports the same
zeroed padding.
"""

from __future__ import annotations

import copy
import functools
import re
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
from mbc_plant.rig_cdr import ENCAPSULATION_BYTES, CdrCodecError, encode_diagnostic_status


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


_NUMPY_TYPES: dict[str, np.dtype[Any]] = {
    "i": np.dtype("<i4"), "I": np.dtype("<u4"), "d": np.dtype("<f8")}
"""numpy's type of each struct code a slot may hold (little endian, struct's standard sizes)."""


def _slot_fields(slots: Sequence[_Slot]) -> list[tuple[int, np.dtype[Any]]]:
    """(buffer offset, numpy type) of each value the slots hold, in order."""
    fields = []
    for at, packer in slots:
        for count, code in re.findall(r"(\d*)([A-Za-z])", packer.format.lstrip("<")):
            if code not in _NUMPY_TYPES:
                raise CdrCodecError(f"CdrEncoder has no numpy type for struct code {code!r}")
            for _ in range(int(count or 1)):
                fields.append((at, _NUMPY_TYPES[code]))
                at += _NUMPY_TYPES[code].itemsize
    return fields


@functools.lru_cache(maxsize=256)
def _splitter(width: int, count: int) -> struct.Struct:
    # One unpack cuts a buffer into `count` bytes objects in C (≈ 17 ns each, against
    # ≈ 110 for a Python loop of slices); a sweep's runs have few distinct lengths.
    return struct.Struct(f"{width}s" * count)


class CdrEncoder:
    """One message type with fixed strings and covariances: ``encode(*values)`` → bytes,
    ``encode_many(*columns)`` → the bytes of n messages.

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
        fields = _slot_fields(self._slots)
        width = len(self._template)
        for at, t in fields:
            if at + t.itemsize > width:
                raise CdrCodecError(
                    f"{type(template).__name__} encoder disagrees with rclpy's serializer: a "
                    f"slot at byte {at} ends past the message's {width} bytes: fix its layout "
                    "in rig_cdr_encoders.py")
        # each message is one record of this type: the values at their offsets, the rest
        # of its bytes the template's
        self._row_type = np.dtype({"names": [f"v{i}" for i in range(len(fields))],
                                   "formats": [t for _, t in fields],
                                   "offsets": [at for at, _ in fields],
                                   "itemsize": width})
        self._row_fields = tuple((f"v{i}", t) for i, (_, t) in enumerate(fields))
        self._template_buffer = bytearray(self._template)
        self._self_check(template, setters)

    @property
    def column_types(self) -> tuple[np.dtype[Any], ...]:
        """The field type of each value encode takes, in order (stamp sec int32, nanosec
        uint32, then the slots'): columns of these types are written without a check."""
        return tuple(t for _, t in self._row_fields)

    def encode_many(self, *columns: npt.ArrayLike) -> tuple[bytes, ...]:
        """``encode`` of n messages at once, each its own bytes: ``columns`` are what encode
        takes (stamp sec, nanosec, then the slots' values), each an array of n values or one
        value for all. The same bytes as encode for every value: floats are written bit for
        bit (NaN payloads, -0.0, subnormals as given), integers must fit their field
        (CdrCodecError otherwise, where encode raises struct.error). Columns already of the
        field's type (int32 sec, uint32 nanosec: mbc_plant.sim_time.StampArrays) skip the
        range check."""
        if len(columns) != len(self._row_fields):
            raise CdrCodecError(f"encode_many takes {len(self._row_fields)} columns, got "
                                f"{len(columns)}")
        arrays = [np.asarray(c) for c in columns]
        if arrays[0].ndim != 1:
            raise CdrCodecError("encode_many: the first column (stamp sec) must be an array "
                                "of n values")
        n = arrays[0].shape[0]
        buffer = self._template_buffer * n  # n templates, one C-level repeat
        rows = np.frombuffer(buffer, dtype=self._row_type)
        for (name, dtype), column in zip(self._row_fields, arrays, strict=True):
            if column.ndim > 1 or (column.ndim == 1 and column.shape[0] != n):
                raise CdrCodecError(f"encode_many: column {name} of shape {column.shape} for "
                                    f"{n} messages")
            if dtype.kind != "f" and column.dtype != dtype:
                _check_fits(column, dtype, name)
            rows[name] = column
        return _splitter(len(self._template), n).unpack(buffer)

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
                f"(got {got.hex()}, expected {expected.hex()}): fix its layout in "
                "rig_cdr_encoders.py")
        # encode_many against encode (just checked): the probe and a second message whose
        # every value differs, so a column written to the wrong field or message shows
        second = [v + 1 for v in probe]
        many = self.encode_many(*(np.array(pair) for pair in zip(probe, second, strict=True)))
        if many != (got, self.encode(*second)) or self.encode_many(
                *(np.zeros(0, dtype=t) for _, t in self._row_fields)) != ():
            raise CdrCodecError(f"{type(template).__name__} encoder: encode_many disagrees "
                                "with encode: fix CdrEncoder.encode_many")


def _check_fits(column: npt.NDArray[Any], dtype: np.dtype[Any], name: str) -> None:
    """CdrCodecError unless every value of ``column`` is an integer ``dtype`` holds (numpy's
    assignment would wrap or truncate it silently)."""
    if column.size == 0:
        return  # nothing to write (np.asarray([]) is float64)
    if column.dtype.kind not in "iu":
        raise CdrCodecError(f"encode_many: column {name} is {column.dtype}, not integers for "
                            f"its {dtype} field")
    info = np.iinfo(dtype)
    if (column.min() < info.min or column.max() > info.max):
        raise CdrCodecError(f"encode_many: column {name} has values outside {dtype} "
                            f"[{info.min}, {info.max}]")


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
    (the rig's recorded once-per-trial messages: descriptor, abort), by
    mbc_plant.rig_cdr.encode_diagnostic_status."""
    return encode_diagnostic_status(
        level=status.level[0], name=status.name, message=status.message,
        hardware_id=status.hardware_id, values=[(kv.key, kv.value) for kv in status.values])


__all__ = [
    "CdrEncoder",
    "clock_encoder",
    "diagnostic_status_cdr",
    "imu_encoder",
    "joint_state_encoder",
    "sensor_truth_encoder",
    "speed_command_encoder",
    "time_reference_encoder",
]
