"""rig_cdr_encoders: the encoders write exactly rclpy's bytes, padding zeroed."""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, TimeReference

from mbc_daq.imu_msgs import UNKNOWN_COVARIANCE, prepare_imu
from mbc_plant import rig_cdr_encoders as cdr
from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr import CdrCodecError
from tests.strategies import float64_bits, ros_text

secs = st.integers(min_value=0, max_value=2**31 - 1)
nanos = st.integers(min_value=0, max_value=999_999_999)
floats = st.floats(allow_nan=False, width=64)
frames = ros_text(max_size=23)


def _assert_same_message(encoder: cdr.CdrEncoder, values: tuple[object, ...],
                         msg: object) -> None:
    """rclpy's bytes except the padding, which the encoder zeroes; and rclpy reads it back."""
    got = encoder.encode(*values)
    rclpy_bytes = bytes(serialize_message(msg))
    assert got == encoder.canonical(rclpy_bytes)
    # rclpy's bytes but for zeros where it left padding (or bytes past the end) uninitialised
    assert len(got) <= len(rclpy_bytes)
    assert all(g == r or g == 0 for g, r in zip(got, rclpy_bytes, strict=False))
    assert deserialize_message(got, type(msg)) == msg
    assert encoder.encode(*values) == got  # the same values, the same bytes


def _imu_template(covariance: tuple[float, ...]) -> Imu:
    msg = Imu()
    prepare_imu(msg, frame_id=rt.GLINK_FRAME, linear_covariance=covariance)
    return msg


@given(secs, nanos)
def test_clock_bytes_are_rclpys(sec: int, nanosec: int) -> None:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    _assert_same_message(cdr.clock_encoder(), (sec, nanosec), msg)


@given(secs, nanos, floats, floats, floats, frames)
def test_speed_command_bytes_are_rclpys(sec: int, nanosec: int, x: float, y: float, z: float,
                                        frame: str) -> None:
    msg = Vector3Stamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.vector.x, msg.vector.y, msg.vector.z = x, y, z
    _assert_same_message(cdr.speed_command_encoder(frame_id=frame), (sec, nanosec, x, y, z), msg)


@given(secs, nanos, floats, floats, floats)
def test_joint_state_bytes_are_rclpys(sec: int, nanosec: int, p: float, v: float,
                                      e: float) -> None:
    msg = JointState(name=[rt.JOINT_NAME], position=[p], velocity=[v], effort=[e])
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    _assert_same_message(cdr.joint_state_encoder(), (sec, nanosec, p, v, e), msg)
    reference = JointState(name=[rt.JOINT_NAME], position=[p], velocity=[v])
    reference.header.stamp = msg.header.stamp
    _assert_same_message(cdr.joint_state_encoder(fields=("position", "velocity")),
                         (sec, nanosec, p, v), reference)


@given(secs, nanos, st.lists(floats, min_size=6, max_size=6), frames)
def test_sensor_truth_bytes_are_rclpys(sec: int, nanosec: int, values: list[float],
                                       frame: str) -> None:
    msg = AccelStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    lin, ang = msg.accel.linear, msg.accel.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = values
    _assert_same_message(cdr.sensor_truth_encoder(frame_id=frame), (sec, nanosec, *values), msg)


@given(secs, nanos, floats, floats, floats,
       st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=3, max_size=3))
def test_imu_bytes_are_rclpys(sec: int, nanosec: int, ax: float, ay: float, az: float,
                              diag: list[float]) -> None:
    covariance = (diag[0], 0.0, 0.0, 0.0, diag[1], 0.0, 0.0, 0.0, diag[2])
    msg = _imu_template(covariance)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    a = msg.linear_acceleration
    a.x, a.y, a.z = ax, ay, az
    encoder = cdr.imu_encoder(_imu_template(covariance))
    _assert_same_message(encoder, (sec, nanosec, ax, ay, az), msg)
    back = deserialize_message(encoder.encode(sec, nanosec, ax, ay, az), Imu)
    assert list(back.orientation_covariance) == list(UNKNOWN_COVARIANCE)
    assert list(back.linear_acceleration_covariance) == list(covariance)


@given(secs, nanos, secs, nanos)
def test_time_reference_bytes_are_rclpys(sec: int, nanosec: int, ref_sec: int,
                                         ref_nanosec: int) -> None:
    msg = TimeReference(source=rt.TIME_REFERENCE_SOURCE)
    msg.header.frame_id = rt.GLINK_FRAME
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.time_ref.sec, msg.time_ref.nanosec = ref_sec, ref_nanosec
    _assert_same_message(cdr.time_reference_encoder(), (sec, nanosec, ref_sec, ref_nanosec), msg)


def test_reference_joint_state_ends_where_its_cdr_ends() -> None:
    """rclpy's serialize_message gives this message 76 bytes, the last 4 uninitialised; its
    CDR is 72: header (stamp 8, frame "" 4 + 1) → 16, name (count 4, "arm_joint" 4 + 10) → 34,
    position (count at 36, 1 double at 40) → 48, velocity (52, 56) → 64, effort (count) → 68,
    plus the 4-byte encapsulation."""
    encoder = cdr.joint_state_encoder(fields=("position", "velocity"))
    data = encoder.encode(1, 2, 0.5, 0.25)
    assert len(data) == 72
    back = deserialize_message(data, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1, 2)
    assert (back.name, list(back.position), list(back.velocity), list(back.effort)) == (
        [rt.JOINT_NAME], [0.5], [0.25], [])


def test_joint_state_fields_are_checked() -> None:
    with pytest.raises(CdrCodecError, match="each must be one of"):
        cdr.joint_state_encoder(fields=("angle",))


def test_a_wrong_layout_fails_at_construction() -> None:
    """The self-check: an encoder whose double slot is 8 bytes off is refused at once."""
    msg = Vector3Stamped()
    msg.header.frame_id = rt.COMMAND_FRAME
    good = cdr.speed_command_encoder()
    (stamp_slot, (at, packer)) = good._slots
    with pytest.raises(CdrCodecError, match="disagrees with rclpy"):
        cdr.CdrEncoder(msg, slots=[stamp_slot, (at + 8, packer)],
                       setters=[cdr._set("header.stamp.sec"),
                                cdr._set("header.stamp.nanosec"),
                                cdr._set("vector.x"), cdr._set("vector.y"),
                                cdr._set("vector.z")])


def test_padding_is_zero_whatever_rclpy_left_there() -> None:
    """rclpy leaves the 2 alignment bytes after "myrio_ao0\\0" uninitialised; ours are 0."""
    data = cdr.speed_command_encoder().encode(1, 2, 3.0, 4.0, 5.0)
    frame_end = 4 + 8 + 4 + len(rt.COMMAND_FRAME) + 1
    assert data[frame_end:frame_end + 2] == b"\0\0"
    assert len(data) == frame_end + 2 + 24


# what a ROS string holds (no surrogates, no NUL): lengths are in UTF-8 bytes
texts = ros_text(max_size=12)


@given(st.integers(min_value=0, max_value=3), texts, texts, texts,
       st.lists(st.tuples(texts, texts), max_size=4))
def test_diagnostic_status_bytes_are_rclpys_with_zero_padding(
        level: int, name: str, message: str, hardware_id: str,
        values: list[tuple[str, str]]) -> None:
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in values])
    rclpy_bytes = bytes(serialize_message(status))
    got = cdr.diagnostic_status_cdr(status)
    assert len(got) == len(rclpy_bytes)
    assert deserialize_message(got, DiagnosticStatus) == status
    # only padding differs, and ours is zero: every differing byte is a zero of ours
    assert all(g == 0 for g, r in zip(got, rclpy_bytes, strict=True) if g != r)


def test_diagnostic_status_padding_is_zero() -> None:
    """After the level octet come 3 padding bytes before the name's length (offset 4)."""
    got = cdr.diagnostic_status_cdr(DiagnosticStatus(level=b"\x01", name="plant"))
    assert got[4:8] == b"\x01\0\0\0"


def test_diagnostic_status_with_nul_is_refused() -> None:
    with pytest.raises(CdrCodecError, match="NUL"):
        cdr.diagnostic_status_cdr(DiagnosticStatus(name="a\x00b"))


# -- encode_many: the bytes of encode, message by message -----------------------------------

ENCODERS: dict[str, Callable[[], cdr.CdrEncoder]] = {
    "clock": cdr.clock_encoder,
    "speed_command": cdr.speed_command_encoder,
    "joint_state": cdr.joint_state_encoder,
    "reference": lambda: cdr.joint_state_encoder(fields=("position", "velocity")),
    "effort": lambda: cdr.joint_state_encoder(fields=("effort",)),
    "sensor_truth": cdr.sensor_truth_encoder,
    "imu": lambda: cdr.imu_encoder(_imu_template((0.25, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0,
                                                  1.0))),
    "time_reference": cdr.time_reference_encoder,
}
_BUILT = {name: build() for name, build in ENCODERS.items()}
_INTS = {np.dtype("<i4"): st.integers(min_value=-2**31, max_value=2**31 - 1),
         np.dtype("<u4"): st.integers(min_value=0, max_value=2**32 - 1)}


@st.composite
def _columns(draw: st.DrawFn, encoder: cdr.CdrEncoder
             ) -> tuple[list[np.ndarray | float], list[tuple[object, ...]]]:
    """encode_many's columns for a drawn run, in a drawn form (the field's own type, int64,
    or a list; a float column sometimes one value for all), and encode's values per message."""
    n = draw(st.integers(min_value=0, max_value=8))
    columns: list[np.ndarray | float] = []
    per_column: list[list[object]] = []
    for i, dtype in enumerate(encoder.column_types):
        if dtype.kind == "f":
            if i > 1 and draw(st.booleans()):
                value = draw(float64_bits())
                columns.append(value)
                per_column.append([value] * n)
                continue
            values = draw(st.lists(float64_bits(), min_size=n, max_size=n))
            # the bits of the drawn floats, exactly (np.array of NaNs keeps their payloads)
            bits = np.array([struct.unpack("<Q", struct.pack("<d", v))[0] for v in values],
                            dtype=np.uint64).view(np.float64)
            columns.append(bits)
            per_column.append(bits.tolist())
        else:
            ints = draw(st.lists(_INTS[dtype], min_size=n, max_size=n))
            form = draw(st.sampled_from(["own", "int64", "list"]))
            column: np.ndarray = np.array(ints, dtype=dtype if form == "own" else np.int64)
            columns.append(column if form != "list" else ints)  # type: ignore[arg-type]
            per_column.append(list(ints))
    return columns, list(zip(*per_column, strict=True)) if per_column[0] else []


@given(st.data(), st.sampled_from(sorted(ENCODERS)))
def test_encode_many_gives_encodes_bytes(data: st.DataObject, name: str) -> None:
    encoder = _BUILT[name]
    columns, messages = data.draw(_columns(encoder))
    many = encoder.encode_many(*columns)
    assert isinstance(many, tuple) and all(type(m) is bytes for m in many)
    assert many == tuple(encoder.encode(*values) for values in messages)


@given(st.lists(float64_bits(), min_size=1, max_size=6))
def test_encode_many_writes_each_floats_bits(values: list[float]) -> None:
    """NaN payloads (quiet or signalling), -0.0 and subnormals land in the bytes as given."""
    encoder = cdr.speed_command_encoder()
    n = len(values)
    column = np.array([struct.unpack("<Q", struct.pack("<d", v))[0] for v in values],
                      dtype=np.uint64).view(np.float64)
    many = encoder.encode_many(np.zeros(n, np.int32), np.zeros(n, np.uint32), column, 0.0, 0.0)
    x_at = len(many[0]) - 24
    assert [m[x_at:x_at + 8] for m in many] == [struct.pack("<d", v) for v in values]


@pytest.mark.parametrize(("sec", "nanosec"), [(2**31, 0), (-2**31 - 1, 0), (0, -1), (0, 2**32)])
def test_encode_many_refuses_an_integer_its_field_cannot_hold(sec: int, nanosec: int) -> None:
    encoder = cdr.clock_encoder()
    with pytest.raises(struct.error):  # what encode does with it
        encoder.encode(sec, nanosec)
    with pytest.raises(CdrCodecError, match="outside"):
        encoder.encode_many(np.array([0, sec]), np.array([0, nanosec]))


def test_encode_many_refuses_columns_that_are_not_the_run() -> None:
    encoder = cdr.time_reference_encoder()
    sec, nanosec = np.zeros(3, np.int32), np.zeros(3, np.uint32)
    with pytest.raises(CdrCodecError, match="takes 4 columns"):
        encoder.encode_many(sec, nanosec)
    with pytest.raises(CdrCodecError, match="not integers"):
        encoder.encode_many(sec, nanosec, np.zeros(3), nanosec)
    with pytest.raises(CdrCodecError, match="shape"):
        encoder.encode_many(sec, nanosec, sec[:2], nanosec)
    with pytest.raises(CdrCodecError, match="first column"):
        encoder.encode_many(0, nanosec, sec, nanosec)
    assert encoder.encode_many(sec[:0], nanosec[:0], sec[:0], nanosec[:0]) == ()


def test_a_wrong_encode_many_fails_at_construction(monkeypatch: pytest.MonkeyPatch) -> None:
    """The self-check covers encode_many too: one that drops the last message is refused."""
    original = cdr.CdrEncoder.encode_many
    monkeypatch.setattr(cdr.CdrEncoder, "encode_many",
                        lambda self, *columns: original(self, *columns)[:1])
    with pytest.raises(CdrCodecError, match="encode_many disagrees with encode"):
        cdr.clock_encoder()
