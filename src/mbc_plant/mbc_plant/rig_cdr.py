"""The rig's per-tick messages read straight from their CDR bytes (no ROS import).

A rig node receives ~9 messages per control tick; turning each back into a Python message
object (a typed subscription) costs several times what the middleware spends moving the bytes
(benchmarks/floor.py measures it), so the per-tick streams are taken raw
(``create_subscription(..., raw=True)``) and the few fields a node needs are read here: the
stamp and the numbers, little-endian CDR, any frame_id, trailing DDS padding ignored. Offline
analysis reads bags with the same functions, so nothing here imports rclpy or a message
package. The encoders, which write exactly rclpy's bytes, are mbc_plant.rig_cdr_encoders.

CDR (XCDR1, as rmw_fastrtps writes it): a 4-byte encapsulation header, then the fields in
order, each aligned to its own size relative to the end of that header.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mbc_plant.sim_time import NS_PER_S

ENCAPSULATION_BYTES = 4
"""The CDR encapsulation header before the fields (their alignment counts from its end)."""
_CDR_LE = b"\x00\x01"
_IMU_BEFORE_LINEAR_ACCELERATION = 4 + 9 + 3 + 9
"""float64 of an Imu before linear_acceleration: orientation, its covariance, angular
velocity, its covariance."""


class CdrCodecError(ValueError):
    """Bytes that are not the expected serialized message, or an encoder that disagrees with
    rclpy's serializer."""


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
    stamp_ns, values = _doubles_after_header(data, _IMU_BEFORE_LINEAR_ACCELERATION + 3)
    return stamp_ns, values[-3], values[-2], values[-1]


def decode_imu_linear_accelerations(rows: npt.NDArray[np.uint8]
                                    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """:func:`decode_imu_linear_acceleration` of n messages at once, ``rows`` (n × L) holding
    their bytes, all with the same frame_id length: (stamps ns, n × 3 accelerations), the
    same integers and float64 bits. CdrCodecError if the rows do not share that layout."""
    return _doubles_after_header_rows(rows, skip=_IMU_BEFORE_LINEAR_ACCELERATION, count=3)


def decode_vector3_stamped_run(messages: Sequence[bytes]
                               ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """:func:`decode_vector3_stamped` of a run of messages: (stamps ns, n × 3 of x, y, z),
    the same integers and float64 bits (and the same CdrCodecError for a message it
    refuses)."""
    return _doubles_after_header_run(messages, count=3)


def decode_accel_stamped_run(messages: Sequence[bytes]
                             ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """:func:`decode_accel_stamped` of a run of messages: (stamps ns, n × 6 of linear x, y,
    z, angular x, y, z), the same integers and float64 bits (and the same CdrCodecError for a
    message it refuses)."""
    return _doubles_after_header_run(messages, count=6)


def _doubles_after_header_run(messages: Sequence[bytes], *, count: int
                              ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """_doubles_after_header of each message, as arrays (see :func:`_run`)."""
    return _run(messages, count=count,
                rows_decoder=lambda rows: _doubles_after_header_rows(rows, skip=0, count=count),
                one_decoder=lambda data: _doubles_after_header(data, count))


def decode_imu_linear_acceleration_run(messages: Sequence[bytes]
                                       ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """:func:`decode_imu_linear_acceleration` of a run of messages: (stamps ns, n × 3 of
    linear_acceleration x, y, z), the same integers and float64 bits (and the same
    CdrCodecError for a message it refuses)."""
    def one(data: bytes) -> tuple[int, tuple[float, ...]]:
        stamp_ns, x, y, z = decode_imu_linear_acceleration(data)
        return stamp_ns, (x, y, z)
    return _run(messages, count=3, rows_decoder=decode_imu_linear_accelerations,
                one_decoder=one)


def _run(messages: Sequence[bytes], *, count: int,
         rows_decoder: Callable[[npt.NDArray[np.uint8]],
                                tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]],
         one_decoder: Callable[[bytes], tuple[int, Sequence[float]]]
         ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """(stamps ns, n × count values) of a run: ``rows_decoder`` on the run's bytes as one
    n × L array when the messages share one layout (one length, frame_id length and
    encapsulation: a rig stream), else ``one_decoder`` message by message (the scalar
    decoder then names what it refuses)."""
    n = len(messages)
    # one length: list.count, not a set (small ints compare by identity, ≈ 2× faster)
    if n and list(map(len, messages)).count(len(messages[0])) == n:
        rows = np.frombuffer(b"".join(messages), dtype=np.uint8).reshape(n, len(messages[0]))
        try:
            return rows_decoder(rows)
        except CdrCodecError:
            pass  # not one layout, or not the message: decoded one by one below
    decoded = [one_decoder(data) for data in messages]
    stamps = np.array([stamp for stamp, _ in decoded], dtype=np.int64).reshape(n)
    values = np.array([v for _, v in decoded], dtype=np.float64).reshape(n, count)
    return stamps, values


def _doubles_after_header_rows(rows: npt.NDArray[np.uint8], *, skip: int, count: int
                               ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """_doubles_after_header's stamp and the ``count`` float64 after the first ``skip`` of
    n messages at once, ``rows`` (n × L) holding their bytes; CdrCodecError unless every row
    has the first's encapsulation (little endian) and frame_id length."""
    n, width = rows.shape
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, count), dtype=np.float64)
    first = bytes(rows[0])
    order = _order(first)
    _, end = _after_header(first, order)
    at = -(-end // 8) * 8 + ENCAPSULATION_BYTES + 8 * skip
    if width < at + 8 * count:
        raise CdrCodecError(f"serialized messages of {width} bytes are too short for "
                            f"{count} float64 after {skip} after their header (need "
                            f"{at + 8 * count})")
    records = np.ascontiguousarray(rows).view(_header_record(width, at, count))[:, 0]
    encapsulation, frame_len = records["encapsulation"], records["frame_len"]
    if (encapsulation != encapsulation[0]).any() or (frame_len != frame_len[0]).any():
        raise CdrCodecError("the messages differ in encapsulation or frame_id length")
    sec = records["sec"].astype(np.int64)
    nanosec = records["nanosec"].astype(np.int64)
    values: npt.NDArray[np.float64] = records["values"].astype(np.float64)
    return sec * NS_PER_S + nanosec, values


@functools.lru_cache(maxsize=64)
def _header_record(width: int, at: int, count: int) -> np.dtype[np.void]:
    """A message of ``width`` bytes as a numpy record: its encapsulation, Header stamp and
    frame_id length, and ``count`` float64 at byte ``at``."""
    return np.dtype({"names": ["encapsulation", "sec", "nanosec", "frame_len", "values"],
                     "formats": ["<u2", "<i4", "<u4", "<u4", ("<f8", (count,))],
                     "offsets": [0, 4, 8, 12, at], "itemsize": width})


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


# -- diagnostic_msgs/DiagnosticStatus ---------------------------------------------------------
# The rig's reports (mbc_plant.rig_reports) and trial descriptors. Its layout: the level octet,
# name, message, hardware_id, then a sequence of KeyValue (key, value); each string a uint32
# length (bytes + 1), its UTF-8 bytes and a NUL, aligned to 4 (padding written as zeros).

_U32 = struct.Struct("<I")
_STATUS_HEADS = tuple(_CDR_LE + bytes((0, 0, level, 0, 0, 0)) for level in range(256))
"""The encapsulation, the level octet and the padding before the name's length, by level."""
_STRING_TAILS = (b"\x00" * 4, b"\x00" * 3, b"\x00" * 2, b"\x00")
"""A string's NUL and the zeros after it to the next 4-byte boundary, by its length mod 4
(every string of a DiagnosticStatus starts 4-aligned: a uint32 length comes first)."""


@functools.lru_cache(maxsize=4096)
def _string_chunk(text: str) -> tuple[bytes, int]:
    """A string as it sits in a DiagnosticStatus, padded to the next 4-byte boundary, and
    that padding's length (the last string of a message has none). Cached: a report's keys,
    envelope and most of its values repeat from one report to the next."""
    encoded = text.encode()
    if b"\x00" in encoded:
        raise CdrCodecError("a DiagnosticStatus string contains NUL, which a ROS string "
                            "cannot hold (the serializer would cut it there)")
    tail = _STRING_TAILS[len(encoded) & 3]
    return _U32.pack(len(encoded) + 1) + encoded + tail, len(tail) - 1


@dataclass(frozen=True, slots=True)
class DiagnosticFields:
    """The fields of a diagnostic_msgs/DiagnosticStatus, as plain values."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]
    """The KeyValues as (key, value), in order."""


def encode_diagnostic_status(*, level: int, name: str, message: str, hardware_id: str,
                             values: Sequence[tuple[str, str]] = ()) -> bytes:
    """The serialized DiagnosticStatus: rclpy's bytes with the alignment padding zeroed.
    CdrCodecError for a string holding NUL (a ROS string cannot: rclpy's serializer would cut
    it there) or a level outside an octet."""
    if not 0 <= level <= 255:
        raise CdrCodecError(f"DiagnosticStatus level {level} does not fit an octet")
    chunk = _string_chunk
    parts = [_STATUS_HEADS[level], chunk(name)[0], chunk(message)[0]]
    last, pad = chunk(hardware_id)
    parts += (last, _U32.pack(len(values)))
    if values:
        for key, value in values:
            parts.append(chunk(key)[0])
            last, pad = chunk(value)
            parts.append(last)
    else:
        pad = 0  # the message ends with the sequence length
    data = b"".join(parts)
    return data[:len(data) - pad] if pad else data


def _read_string(data: bytes, at: int, end: int) -> tuple[str, int]:
    """The string whose length is at the next 4-byte boundary from ``at``, and the offset
    just past its NUL."""
    at = (at + 3) & ~3
    if at + 4 > end:
        raise CdrCodecError(f"serialized DiagnosticStatus of {end} bytes is cut short")
    (n,) = _U32.unpack_from(data, at)
    stop = at + 3 + n  # the NUL's offset
    if n == 0 or stop >= end:
        raise CdrCodecError(f"serialized DiagnosticStatus of {end} bytes has a string of "
                            f"{n} bytes at {at}: cut short or without its NUL")
    if data[stop] != 0 or data.find(0, at + 4, stop) >= 0:
        raise CdrCodecError("a DiagnosticStatus string does not end at its one NUL")
    try:
        return data[at + 4:stop].decode(), stop + 1
    except UnicodeDecodeError as err:
        raise CdrCodecError(f"a DiagnosticStatus string is not UTF-8 ({err})") from None


def decode_diagnostic_status(data: bytes) -> DiagnosticFields:
    """The fields of a serialized DiagnosticStatus, equal to rclpy's deserialize_message.

    Stricter than rclpy, so that what decodes is what :func:`encode_diagnostic_status`
    writes: CdrCodecError for truncated data, a string without its NUL or holding one (rclpy
    would cut it there), invalid UTF-8, or more than alignment padding after the message."""
    data = bytes(data)
    fields = _decode_diagnostic_status_at_once(data)
    return fields if fields is not None else _decode_diagnostic_status_strictly(data)


def _decode_diagnostic_status_at_once(data: bytes) -> DiagnosticFields | None:
    """decode_diagnostic_status of bytes it accepts, or None: the strings are cut out by
    their lengths alone and what the strict reader checks string by string is checked once
    on all of them (each one's NUL where its length puts it and no other, the UTF-8 of their
    concatenation, the message's end); anything else goes to the strict reader, which names
    what it refuses. A report's 20–40 strings cost ≈ 1 µs each string by string."""
    if data[:2] != _CDR_LE:
        return None
    pieces: list[bytes] = []  # each string's bytes and its NUL, as its length says
    lengths: list[int] = []  # each string's length without the NUL
    at = (ENCAPSULATION_BYTES + 1 + 3) & ~3  # after the level octet, 4-aligned
    try:
        at, _ = _cut_strings(data, at, 3, pieces, lengths)  # name, message, hardware_id
        (n_values,) = _U32.unpack_from(data, at)
        at += 4
        if n_values * 10 > len(data) - at:
            return None
        at, end = _cut_strings(data, at, 2 * n_values, pieces, lengths)
    except struct.error:  # a length past the data
        return None
    if not 0 <= len(data) - end < 4:
        return None
    joined = b"".join(pieces)
    lengths.append(0)  # after the last NUL
    # the NULs exactly at the pieces' ends (none missing, none inside, no piece cut short)
    if list(map(len, joined.split(b"\x00"))) != lengths:
        return None
    try:
        # UTF-8 never has a NUL byte inside a character, so the whole decodes iff each does
        texts = joined.decode().split("\x00")
    except UnicodeDecodeError:
        return None
    return DiagnosticFields(level=data[ENCAPSULATION_BYTES], name=texts[0], message=texts[1],
                            hardware_id=texts[2],
                            values=tuple(zip(texts[3:-1:2], texts[4:-1:2], strict=True)))


def _cut_strings(data: bytes, at: int, count: int, pieces: list[bytes],
                 lengths: list[int]) -> tuple[int, int]:
    """Cut ``count`` CDR strings from ``at`` by their lengths alone, appending each one's
    bytes (with its NUL, as its length says) to ``pieces`` and its length without the NUL to
    ``lengths``: (the 4-aligned offset after them, the end of the last, or ``at`` for none).
    struct.error for a length past the data."""
    unpack = _U32.unpack_from
    end = at
    for _ in range(count):
        (n,) = unpack(data, at)
        at += 4
        pieces.append(data[at:at + n])
        lengths.append(n - 1)
        end = at + n
        at = (end + 3) & ~3
    return at, end


def _decode_diagnostic_status_strictly(data: bytes) -> DiagnosticFields:
    """decode_diagnostic_status string by string, each checked as it is read: the reference
    of the at-once reader, and what raises the error for bytes that reader does not take."""
    end = len(data)
    if end < ENCAPSULATION_BYTES + 1:
        raise CdrCodecError(f"serialized DiagnosticStatus of {end} bytes is too short")
    _order(data)
    name, at = _read_string(data, ENCAPSULATION_BYTES + 1, end)
    message, at = _read_string(data, at, end)
    hardware_id, at = _read_string(data, at, end)
    at = (at + 3) & ~3
    if at + 4 > end:
        raise CdrCodecError(f"serialized DiagnosticStatus of {end} bytes is cut short")
    (n_values,) = _U32.unpack_from(data, at)
    at += 4
    if n_values * 10 > end - at:  # a KeyValue takes at least 2 × (4 + 1) bytes: refuse early
        raise CdrCodecError(f"serialized DiagnosticStatus of {end} bytes is too short for "
                            f"{n_values} KeyValues")
    texts = []
    for _ in range(2 * n_values):
        text, at = _read_string(data, at, end)
        texts.append(text)
    if end - at >= 4:
        raise CdrCodecError(f"serialized DiagnosticStatus has {end - at} bytes after its "
                            "end (more than alignment padding)")
    return DiagnosticFields(level=data[ENCAPSULATION_BYTES], name=name, message=message,
                            hardware_id=hardware_id,
                            values=tuple(zip(texts[::2], texts[1::2], strict=True)))


__all__ = [
    "ENCAPSULATION_BYTES",
    "CdrCodecError",
    "DiagnosticFields",
    "decode_accel_stamped",
    "decode_accel_stamped_run",
    "decode_diagnostic_status",
    "decode_header_frame_id",
    "decode_imu_linear_acceleration",
    "decode_imu_linear_acceleration_run",
    "decode_imu_linear_accelerations",
    "decode_joint_state",
    "decode_vector3_stamped",
    "decode_vector3_stamped_run",
    "encode_diagnostic_status",
]
