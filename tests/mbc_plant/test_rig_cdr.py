"""rig_cdr: the decoders read back what rclpy wrote (and refuse what it did not)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from mbc_daq.imu_msgs import prepare_imu
from mbc_plant import rig_cdr as cdr
from mbc_plant import rig_cdr_encoders as encoders
from tests.strategies import float64_bits, ros_text

secs = st.integers(min_value=0, max_value=2**31 - 1)
nanos = st.integers(min_value=0, max_value=999_999_999)
floats = st.floats(allow_nan=False, width=64)
frames = ros_text(max_size=23)


def _imu(sec: int, nanosec: int, accel: tuple[float, float, float], *, frame: str) -> bytes:
    msg = Imu()
    prepare_imu(msg, frame_id=frame, linear_covariance=(0.5,) * 9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    a = msg.linear_acceleration
    a.x, a.y, a.z = accel
    return bytes(serialize_message(msg))


@given(secs, nanos, floats, floats, floats, frames)
def test_vector3_stamped_decodes_back(sec: int, nanosec: int, x: float, y: float, z: float,
                                      frame: str) -> None:
    msg = Vector3Stamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.vector.x, msg.vector.y, msg.vector.z = x, y, z
    data = bytes(serialize_message(msg))
    assert cdr.decode_vector3_stamped(data) == (sec * 1_000_000_000 + nanosec, x, y, z)
    # DDS pads payloads to 4 bytes across processes: trailing bytes are ignored
    assert cdr.decode_vector3_stamped(data + b"\0\0\0") == cdr.decode_vector3_stamped(data)


@given(secs, nanos, st.lists(floats, min_size=6, max_size=6), frames)
def test_accel_stamped_decodes_back(sec: int, nanosec: int, values: list[float],
                                    frame: str) -> None:
    msg = AccelStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    lin, ang = msg.accel.linear, msg.accel.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = values
    data = bytes(serialize_message(msg))
    assert cdr.decode_accel_stamped(data) == (sec * 1_000_000_000 + nanosec, tuple(values))


@given(secs, nanos, floats, floats, floats, frames)
def test_imu_linear_acceleration_decodes_back(sec: int, nanosec: int, ax: float, ay: float,
                                              az: float, frame: str) -> None:
    data = _imu(sec, nanosec, (ax, ay, az), frame=frame)
    assert cdr.decode_imu_linear_acceleration(data) == (sec * 1_000_000_000 + nanosec,
                                                        ax, ay, az)


def test_decoders_refuse_what_is_not_the_message() -> None:
    with pytest.raises(cdr.CdrCodecError, match="too short"):
        cdr.decode_vector3_stamped(b"\x00\x01\x00\x00" + bytes(8))
    with pytest.raises(cdr.CdrCodecError, match="encapsulation"):
        cdr.decode_accel_stamped(b"\x00\x00\x00\x00" + bytes(60))
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 1, 2
    with pytest.raises(cdr.CdrCodecError):  # a Clock is not an Imu
        cdr.decode_imu_linear_acceleration(bytes(serialize_message(clock)))


@given(secs, nanos, frames, st.lists(frames, max_size=3),
       *(st.lists(floats, max_size=3) for _ in range(3)))
def test_joint_state_and_frame_decode_back(sec: int, nanosec: int, frame: str,
                                           names: list[str], p: list[float], v: list[float],
                                           e: list[float]) -> None:
    msg = JointState(name=names, position=p, velocity=v, effort=e)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    data = bytes(serialize_message(msg))
    assert cdr.decode_joint_state(data) == (sec * 1_000_000_000 + nanosec, tuple(p),
                                            tuple(v), tuple(e))
    assert cdr.decode_header_frame_id(data) == frame
    with pytest.raises(cdr.CdrCodecError):  # cut inside the header or the name sequence
        cdr.decode_joint_state(data[:20])


@given(st.lists(st.tuples(secs, nanos, floats, floats, floats), max_size=20), frames)
def test_imu_rows_decode_as_the_messages_do(rows: list[tuple[int, int, float, float, float]],
                                            frame: str) -> None:
    data = [_imu(sec, nanosec, (ax, ay, az), frame=frame) for sec, nanosec, ax, ay, az in rows]
    array = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(len(rows), -1) if rows \
        else np.zeros((0, 0), dtype=np.uint8)
    stamps, accel = cdr.decode_imu_linear_accelerations(array)
    one_by_one = [cdr.decode_imu_linear_acceleration(d) for d in data]
    assert stamps.tolist() == [s for s, *_ in one_by_one]
    assert accel.tobytes() == np.asarray([a for _, *a in one_by_one],
                                         dtype=np.float64).reshape(-1, 3).tobytes()



# -- runs of one layout: the scalar decoders' integers and float64 bits ---------------------

def _vector3(data: bytes) -> tuple[int, list[float]]:
    stamp, x, y, z = cdr.decode_vector3_stamped(data)
    return stamp, [x, y, z]


def _accel(data: bytes) -> tuple[int, list[float]]:
    stamp, values = cdr.decode_accel_stamped(data)
    return stamp, list(values)


_RUN_DECODERS = {
    "vector3": (cdr.decode_vector3_stamped_run, _vector3,
                lambda frame: encoders.speed_command_encoder(frame_id=frame), 3),
    "accel": (cdr.decode_accel_stamped_run, _accel,
              lambda frame: encoders.sensor_truth_encoder(frame_id=frame), 6),
}
any_secs = st.integers(min_value=-2**31, max_value=2**31 - 1)
any_nanos = st.integers(min_value=0, max_value=2**32 - 1)


def _same_as_one_by_one(name: str, messages: list[bytes]) -> None:
    decode_run, decode_one, _, count = _RUN_DECODERS[name]
    stamps, values = decode_run(messages)
    one_by_one = [decode_one(m) for m in messages]
    assert stamps.dtype == np.int64 and stamps.tolist() == [s for s, _ in one_by_one]
    assert values.shape == (len(messages), count)
    assert values.tobytes() == struct.pack(f"<{count * len(messages)}d",
                                           *(v for _, vs in one_by_one for v in vs))


@given(st.sampled_from(sorted(_RUN_DECODERS)), st.lists(frames, min_size=1, max_size=3),
       st.data())
def test_a_run_decodes_as_its_messages_do(name: str, frame_choices: list[str],
                                          data: st.DataObject) -> None:
    """One frame for the whole run (the vectorised path) or several (frame_ids of other
    lengths: message by message); DDS's trailing padding on some of them; any stamp and
    float64 bits (NaN payloads, -0.0, subnormals, inf)."""
    *_, make_encoder, count = _RUN_DECODERS[name]
    pads = data.draw(st.sampled_from([[b""], [b"\0\0\0"], [b"", b"\0\0\0"]]))
    run = data.draw(st.lists(st.tuples(st.sampled_from(frame_choices), any_secs, any_nanos,
                                       st.lists(float64_bits(), min_size=count,
                                                max_size=count),
                                       st.sampled_from(pads)),
                             max_size=12))
    built = {frame: make_encoder(frame) for frame in frame_choices}
    messages = [built[frame].encode(sec, nanosec, *values) + pad
                for frame, sec, nanosec, values, pad in run]
    _same_as_one_by_one(name, messages)


def test_a_run_of_frame_ids_of_other_lengths_but_one_size_decodes_as_its_messages_do() -> None:
    """"ab" and "abc" give one message size (the doubles' alignment absorbs the byte): the
    rows do not share a layout, so the run is decoded message by message."""
    for name, (_, _, make_encoder, count) in _RUN_DECODERS.items():
        messages = [make_encoder(frame).encode(k, 7, *([1.5 * k] * count))
                    for k, frame in enumerate(["ab", "abc", "ab"])]
        assert len({len(m) for m in messages}) == 1
        _same_as_one_by_one(name, messages)


@given(st.sampled_from(sorted(_RUN_DECODERS)), st.integers(min_value=0, max_value=5))
def test_a_run_refuses_what_its_scalar_decoder_refuses(name: str, bad_at: int) -> None:
    decode_run, decode_one, make_encoder, _ = _RUN_DECODERS[name]
    encoder = make_encoder("frame")
    messages = [encoder.encode_many(np.arange(6, dtype=np.int32), np.zeros(6, np.uint32),
                                    *([0.5] * (len(encoder.column_types) - 2)))][0]
    run = list(messages)
    run[bad_at] = b"\x00\x00" + run[bad_at][2:]  # big-endian encapsulation, same length
    with pytest.raises(cdr.CdrCodecError, match="encapsulation") as scalar:
        decode_one(run[bad_at])
    with pytest.raises(cdr.CdrCodecError) as vectorised:
        decode_run(run)
    assert str(vectorised.value) == str(scalar.value)
    run[bad_at] = messages[bad_at][:20]  # cut short
    with pytest.raises(cdr.CdrCodecError, match="too short"):
        decode_run(run)


def test_an_empty_run_is_empty_arrays() -> None:
    for decode_run, _, _, count in _RUN_DECODERS.values():
        stamps, values = decode_run([])
        assert stamps.shape == (0,) and stamps.dtype == np.int64
        assert values.shape == (0, count) and values.dtype == np.float64


def test_imu_rows_of_different_frame_lengths_are_refused() -> None:
    """The rows decoder needs one layout (its callers cut rows of one length)."""
    data = [_imu(1, 2, (0.0, 0.0, 0.0), frame="ab"), _imu(1, 2, (0.0, 0.0, 0.0), frame="abc")]
    assert len(data[0]) == len(data[1])  # the doubles' alignment absorbs the extra byte
    rows = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(2, -1)
    with pytest.raises(cdr.CdrCodecError, match="frame_id length"):
        cdr.decode_imu_linear_accelerations(rows)


# -- DiagnosticStatus: encode is rclpy's serializer (padding zeroed), decode its deserializer --

diag_texts = ros_text(max_size=16)  # any unicode without NUL or surrogates, empty included
diag_fields = st.builds(
    cdr.DiagnosticFields, level=st.integers(min_value=0, max_value=255), name=diag_texts,
    message=diag_texts, hardware_id=diag_texts,
    values=st.lists(st.tuples(diag_texts, diag_texts), max_size=20).map(tuple))


def _status(f: cdr.DiagnosticFields) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([f.level]), name=f.name, message=f.message,
                            hardware_id=f.hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in f.values])


def _encode(f: cdr.DiagnosticFields) -> bytes:
    return cdr.encode_diagnostic_status(level=f.level, name=f.name, message=f.message,
                                        hardware_id=f.hardware_id, values=f.values)


def _fields_of(status: DiagnosticStatus) -> cdr.DiagnosticFields:
    return cdr.DiagnosticFields(
        level=status.level[0], name=status.name, message=status.message,
        hardware_id=status.hardware_id,
        values=tuple((kv.key, kv.value) for kv in status.values))


@given(diag_fields)
def test_diagnostic_status_encodes_as_rclpy_with_zero_padding(f: cdr.DiagnosticFields) -> None:
    got = _encode(f)
    rclpy_bytes = bytes(serialize_message(_status(f)))
    assert len(got) == len(rclpy_bytes)
    assert deserialize_message(got, DiagnosticStatus) == _status(f)
    # only padding differs, and ours is zero: every differing byte is a zero of ours
    assert all(g == 0 for g, r in zip(got, rclpy_bytes, strict=True) if g != r)


@given(diag_fields)
def test_a_diagnostic_status_encoder_writes_what_encode_writes(
        f: cdr.DiagnosticFields) -> None:
    """The envelope and keys fixed once, any values (none included) in the keys' order."""
    encoder = cdr.DiagnosticStatusEncoder(level=f.level, name=f.name, message=f.message,
                                          hardware_id=f.hardware_id,
                                          keys=[key for key, _ in f.values])
    assert encoder.encode([value for _, value in f.values]) == _encode(f)
    with pytest.raises(cdr.CdrCodecError, match="values for"):
        encoder.encode([value for _, value in f.values] + ["extra"])


def test_a_diagnostic_status_encoder_refuses_what_encode_refuses() -> None:
    with pytest.raises(cdr.CdrCodecError, match="NUL"):
        cdr.DiagnosticStatusEncoder(level=0, name="n", message="m", hardware_id="h",
                                    keys=["a\x00b"])
    with pytest.raises(cdr.CdrCodecError, match="does not fit an octet"):
        cdr.DiagnosticStatusEncoder(level=256, name="n", message="m", hardware_id="h",
                                    keys=[])
    encoder = cdr.DiagnosticStatusEncoder(level=0, name="n", message="m", hardware_id="h",
                                          keys=["k"])
    with pytest.raises(cdr.CdrCodecError, match="NUL"):
        encoder.encode(["a\x00b"])


@given(diag_fields)
def test_diagnostic_status_decodes_as_rclpy(f: cdr.DiagnosticFields) -> None:
    for data in (_encode(f), bytes(serialize_message(_status(f)))):
        got = cdr.decode_diagnostic_status(data)
        assert got == _fields_of(deserialize_message(data, DiagnosticStatus)) == f


def test_diagnostic_status_padding_and_level_byte() -> None:
    """The level octet, then 3 zero bytes before the name's length (payload offset 4)."""
    data = cdr.encode_diagnostic_status(level=200, name="plant", message="", hardware_id="")
    assert data[:12] == b"\x00\x01\x00\x00\xc8\0\0\0\x06\0\0\0"
    assert cdr.decode_diagnostic_status(data).level == 200


@given(diag_fields, st.data())
def test_a_truncated_diagnostic_status_is_refused_by_both(f: cdr.DiagnosticFields,
                                                          data: st.DataObject) -> None:
    full = _encode(f)
    cut = full[:data.draw(st.integers(min_value=0, max_value=len(full) - 1))]
    with pytest.raises(cdr.CdrCodecError):
        cdr.decode_diagnostic_status(cut)
    with pytest.raises(Exception):  # noqa: B017 - rclpy raises a bare RuntimeError
        deserialize_message(cut, DiagnosticStatus)


@pytest.mark.parametrize("where", ["name", "message", "hardware_id", "key", "value"])
def test_nul_in_a_diagnostic_status_string_is_refused_both_ways(where: str) -> None:
    texts = {"name": "n", "message": "m", "hardware_id": "h", "key": "k", "value": "v"}
    texts[where] = "a\x00b"
    with pytest.raises(cdr.CdrCodecError, match="NUL"):
        cdr.encode_diagnostic_status(level=0, name=texts["name"], message=texts["message"],
                                     hardware_id=texts["hardware_id"],
                                     values=[(texts["key"], texts["value"])])
    # the same bytes with the NUL written in: rclpy would cut the string, we refuse
    texts[where] = "a?b"
    data = cdr.encode_diagnostic_status(level=0, name=texts["name"], message=texts["message"],
                                        hardware_id=texts["hardware_id"],
                                        values=[(texts["key"], texts["value"])])
    with pytest.raises(cdr.CdrCodecError, match="NUL"):
        cdr.decode_diagnostic_status(data.replace(b"a?b", b"a\x00b"))


def test_diagnostic_status_decode_refuses_what_encode_cannot_write() -> None:
    data = cdr.encode_diagnostic_status(level=1, name="é", message="m", hardware_id="h",
                                        values=[("k", "v")])
    with pytest.raises(cdr.CdrCodecError, match="UTF-8"):  # rclpy would write U+FFFD
        cdr.decode_diagnostic_status(data.replace("é".encode(), b"\xff\xfe"))
    assert cdr.decode_diagnostic_status(data + b"\0\0\0").values == (("k", "v"),)
    with pytest.raises(cdr.CdrCodecError, match="after its end"):
        cdr.decode_diagnostic_status(data + b"\0\0\0\0")
    with pytest.raises(cdr.CdrCodecError, match="not 0001"):
        cdr.decode_diagnostic_status(b"\x00\x00" + data[2:])
    with pytest.raises(cdr.CdrCodecError, match="does not fit an octet"):
        cdr.encode_diagnostic_status(level=256, name="", message="", hardware_id="")
    empty = cdr.encode_diagnostic_status(level=1, name="n", message="m", hardware_id="h")
    huge = empty[:-4] + struct.pack("<I", 2**31)  # the KeyValue count, past the data
    with pytest.raises(cdr.CdrCodecError, match="too short for 2147483648 KeyValues"):
        cdr.decode_diagnostic_status(huge)


def _strict_or_error(data: bytes) -> cdr.DiagnosticFields | str:
    try:
        return cdr._decode_diagnostic_status_strictly(data)
    except cdr.CdrCodecError as err:
        return str(err)


@given(diag_fields, st.data())
def test_diagnostic_status_read_at_once_is_the_strict_reader(f: cdr.DiagnosticFields,
                                                             data: st.DataObject) -> None:
    """The at-once reader gives the strict reader's fields for what it accepts and leaves
    everything else (the strict reader's errors) to it: on rig-written bytes, then on the
    same bytes with a byte changed (a length, a NUL, UTF-8, padding), cut or extended."""
    good = _encode(f)
    assert cdr._decode_diagnostic_status_at_once(good) == f == cdr.decode_diagnostic_status(good)
    at = data.draw(st.integers(min_value=0, max_value=len(good) - 1))
    byte = data.draw(st.sampled_from([0, 1, 0x80, 0xC3, 0xFF, good[at] ^ 1, good[at] + 4 & 255]))
    tail = data.draw(st.binary(max_size=6))
    for bad in (good[:at] + bytes([byte]) + good[at + 1:], good[:at], good + tail):
        strict = _strict_or_error(bad)
        at_once = cdr._decode_diagnostic_status_at_once(bad)
        assert at_once is None or at_once == strict
        if isinstance(strict, str):
            assert at_once is None
            with pytest.raises(cdr.CdrCodecError) as raised:
                cdr.decode_diagnostic_status(bad)
            assert str(raised.value) == strict
        else:
            assert cdr.decode_diagnostic_status(bad) == strict
