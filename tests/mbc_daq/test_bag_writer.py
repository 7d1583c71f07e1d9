"""mbc_daq.bag.writer: bags written by Rosbag2McapWriter, checked against independent readers.

Independent references: rosbags (its own rosbag2 reader, CDR decoder, typestores and RIHS01
implementation), mcap + mcap_ros2 (their own MCAP parser and ros2msg schema parser) and PyYAML.
"""

from __future__ import annotations

import errno
import io
import itertools
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Infinite
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from std_msgs.msg import Float64MultiArray

from mbc_daq.bag import (
    BagClosedError,
    BagExistsError,
    DuplicateTopicError,
    InvalidQosError,
    InvalidTimestampError,
    InvalidTopicError,
    InvalidTypeNameError,
    MessageDefinitionNotFoundError,
    QosDescription,
    Rosbag2McapWriter,
    UnknownTopicError,
    bag_is_complete,
    iter_bag_messages,
)
from mbc_daq.bag import writer as bag_writer
from mbc_daq.bag.writer import uses_write_thread
from tests.mbc_daq._bags import (
    CLOCK,
    F64_ARRAY,
    IMU,
    INT64_MAX,
    JAZZY,
    JOINT_STATE,
    Recorded,
    header_time_ns,
    log_time_sorted,
    qos_profile,
    values_of,
)

QOS_KEYS = [
    "history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
    "liveliness_lease_duration", "avoid_ros_namespace_conventions",
]


def test_rosbags_reader_opens_bag_and_decodes_every_message(recorded: Recorded) -> None:
    with RosbagsReader(recorded.bag_dir) as reader:
        assert reader.message_count == len(recorded.sent)
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {s.topic for s in recorded.sent}
        for topic, conn in conns.items():
            expected_type = next(s.type_name for s in recorded.sent if s.topic == topic)
            assert conn.msgtype == expected_type
            assert conn.digest == JAZZY.hash_rihs01(expected_type)
            assert conn.msgcount == sum(1 for s in recorded.sent if s.topic == topic)
        got = [(conn.topic, ts, bytes(raw)) for conn, ts, raw in reader.messages()]
        decoded = [JAZZY.deserialize_cdr(raw, conns[topic].msgtype) for topic, _, raw in got]
    want = log_time_sorted(recorded.sent)
    assert sorted((t, ts, raw) for t, ts, raw in got) == \
        sorted((s.topic, s.log_time_ns, s.data) for s in want)
    by_key = {(s.topic, s.log_time_ns): s for s in recorded.sent}
    for (topic, ts, _), msg in zip(got, decoded, strict=True):
        s = by_key[(topic, ts)]
        assert values_of(s.type_name, msg) == s.values
        assert header_time_ns(s.type_name, msg) in (None, ts)


def test_rosbags_decodes_with_only_the_bags_own_definitions(recorded: Recorded) -> None:
    store = get_typestore(Stores.EMPTY)
    with RosbagsReader(recorded.bag_dir) as reader:
        for conn in reader.connections:
            assert conn.msgdef.format.name == "MSG"
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        count = 0
        for conn, ts, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            sent = next(s for s in recorded.sent
                        if s.topic == conn.topic and s.log_time_ns == ts)
            assert values_of(conn.msgtype, msg) == sent.values
            count += 1
    assert count == len(recorded.sent)


def test_mcap_ros2_decoder_decodes_every_message(recorded: Recorded) -> None:
    path = recorded.bag_dir / "trial_m1_rz1_0.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = list(reader.iter_decoded_messages(log_time_order=True))
    want = log_time_sorted(recorded.sent)
    assert len(got) == len(want)
    for (schema, channel, message, decoded), s in zip(got, want, strict=True):
        assert schema is not None
        assert (channel.topic, schema.name, message.log_time) == \
            (s.topic, s.type_name, s.log_time_ns)
        assert message.publish_time == s.log_time_ns
        assert message.data == s.data
        assert values_of(s.type_name, decoded) == s.values


def test_mcap_header_schemas_and_channel_metadata(recorded: Recorded) -> None:
    with open(recorded.bag_dir / "trial_m1_rz1_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert header.library.startswith("mbc_daq.bag") and "mcap-python/" in header.library
    assert summary is not None
    assert sorted(s.name for s in summary.schemas.values()) == \
        sorted({CLOCK, F64_ARRAY, JOINT_STATE, IMU})
    assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "cdr"
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert channel.metadata["topic_type_hash"] == JAZZY.hash_rihs01(schema.name)
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == \
            recorded.qos[channel.topic]
        for profile in yaml.safe_load(channel.metadata["offered_qos_profiles"]):
            assert list(profile) == QOS_KEYS


def test_metadata_record_inside_mcap_matches_metadata_yaml(recorded: Recorded) -> None:
    info = yaml.safe_load((recorded.bag_dir / "metadata.yaml").read_text())
    with open(recorded.bag_dir / "trial_m1_rz1_0.mcap", "rb") as f:
        records = list(make_reader(f).iter_metadata())
    assert [r.name for r in records] == ["rosbag2"]
    assert yaml.safe_load(records[0].metadata["serialized_metadata"]) == \
        info["rosbag2_bagfile_information"]


def test_exception_inside_with_block_aborts_without_metadata(tmp_path: Path) -> None:
    bag_dir = tmp_path / "aborted"
    data = serialize_message(Float64MultiArray(data=[1.0]))
    with pytest.raises(RuntimeError, match="trial failed"), Rosbag2McapWriter(bag_dir) as bag:
        bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
        bag.write("/x", data, 5)
        raise RuntimeError("trial failed")
    assert not (bag_dir / "metadata.yaml").exists()
    assert not bag_is_complete(bag_dir)
    with open(bag_dir / "aborted_0.mcap", "rb") as f:  # the MCAP itself was still finished
        assert [m.data for _, _, m in make_reader(f).iter_messages()] == [data]
    with pytest.raises(BagClosedError):
        bag.write("/x", data, 6)


def test_writer_rejects_misuse_with_specific_errors(tmp_path: Path) -> None:
    data = serialize_message(Float64MultiArray(data=[1.0]))
    bag = Rosbag2McapWriter(tmp_path / "errs")
    bag.add_topic("/x", F64_ARRAY, qos=qos_profile(depth=1))
    with pytest.raises(DuplicateTopicError):
        bag.add_topic("/x", F64_ARRAY, qos=qos_profile(depth=1))
    with pytest.raises(InvalidTopicError):
        bag.add_topic("relative/name", F64_ARRAY, qos=qos_profile(depth=1))
    with pytest.raises(InvalidTopicError):
        bag.add_topic("/bad name", F64_ARRAY, qos=qos_profile(depth=1))
    with pytest.raises(InvalidTypeNameError):
        bag.add_topic("/y", "Float64MultiArray", qos=qos_profile(depth=1))
    with pytest.raises(MessageDefinitionNotFoundError, match="no_such_msgs"):
        bag.add_topic("/y", "no_such_msgs/msg/Thing", qos=qos_profile(depth=1))
    with pytest.raises(MessageDefinitionNotFoundError):
        bag.add_topic("/y", "std_msgs/msg/NoSuchType", qos=qos_profile(depth=1))
    with pytest.raises(InvalidQosError):
        bag.add_topic("/y", F64_ARRAY, qos="reliable")  # type: ignore[arg-type]
    with pytest.raises(UnknownTopicError, match="add_topic"):
        bag.write("/nope", data, 0)
    for bad_time in (-1, 1 << 63, 1.5):
        with pytest.raises(InvalidTimestampError):
            bag.write("/x", data, bad_time)  # type: ignore[arg-type]
    bag.write("/x", bytearray(data), 10)
    first = bag.close()
    assert bag.close() == first  # idempotent
    assert first.message_count == 1
    with pytest.raises(BagClosedError):
        bag.write("/x", data, 11)
    with pytest.raises(BagClosedError):
        bag.add_topic("/z", F64_ARRAY, qos=qos_profile(depth=1))


@pytest.mark.parametrize("seal", [False, True])
@pytest.mark.parametrize("cuts", [(), (1, 2, 900), (333, 334, 2000)])
def test_write_batch_records_what_write_records(recorded: Recorded, tmp_path: Path,
                                                cuts: tuple[int, ...], seal: bool) -> None:
    """Columns in batches (of one message, several, the whole trial; a topic table in its
    own order, with a topic the batch does not use; the messages' lengths given to every
    other batch, as the recorder gives them) give write()'s bag byte for byte; also sealed
    after the last message and given its custom data only then, as the analyzer does (the
    last chunk compressed on the bag's thread while it works out the RMS)."""
    bag_dir = tmp_path / "trial_m1_rz1"  # same name: same file names inside the MCAP
    with Rosbag2McapWriter(bag_dir, chunk_size_bytes=16 * 1024, background=seal,
                           custom_data=None if seal else recorded.custom_data) as bag:
        bag.add_topic("/clock", CLOCK, qos=qos_profile(
            depth=1, history=HistoryPolicy.KEEP_LAST,
            durability=DurabilityPolicy.TRANSIENT_LOCAL, deadline=Infinite))
        qos_reliable = qos_profile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        bag.add_topic("/profile/command", F64_ARRAY, qos=qos_reliable)
        bag.add_topic("/plant/joint_states", JOINT_STATE, qos=[qos_reliable, qos_reliable])
        bag.add_topic("/glink/imu", IMU, qos=QosDescription(depth=50))
        table = ("/glink/imu", "/not/used", "/plant/joint_states", "/clock",
                 "/profile/command")
        bounds = [0, *cuts, len(recorded.sent)]
        for k, (start, stop) in enumerate(itertools.pairwise(bounds)):
            sent = recorded.sent[start:stop]
            bag.write_batch(table, np.array([table.index(s.topic) for s in sent]),
                            np.array([s.log_time_ns for s in sent], dtype=np.int64),
                            [s.data for s in sent], np.array([len(s.data) for s in sent],
                                                             dtype=np.int64) if k % 2 else None)
        if seal:
            bag.seal()
            bag.seal()
            last = recorded.sent[-1]
            with pytest.raises(BagClosedError, match="sealed"):
                bag.write(last.topic, last.data, last.log_time_ns)
            with pytest.raises(BagClosedError, match="sealed"):
                bag.write_batch(table, np.array([0]), np.array([1]), [last.data])
            with pytest.raises(BagClosedError, match="sealed"):
                bag.add_topic("/late", F64_ARRAY, qos=QosDescription())
            bag.update_custom_data(recorded.custom_data)
    for name in ("trial_m1_rz1_0.mcap", "metadata.yaml"):
        assert (bag_dir / name).read_bytes() == (recorded.bag_dir / name).read_bytes(), name


@pytest.mark.parametrize("background", [False, True])
def test_a_sealed_bag_aborted_keeps_every_message_without_metadata(
        tmp_path: Path, background: bool) -> None:
    data = serialize_message(Float64MultiArray(data=[1.0, 2.0]))
    bag = Rosbag2McapWriter(tmp_path / "sealed", chunk_size_bytes=1024, background=background)
    bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
    bag.write_batch(("/x",), np.zeros(100, dtype=np.intp), np.arange(100), [data] * 100)
    bag.seal()
    bag.abort()
    assert not bag_is_complete(tmp_path / "sealed")
    with (tmp_path / "sealed" / "sealed_0.mcap").open("rb") as f:
        assert [m.log_time for _, _, m in make_reader(f).iter_messages()] == list(range(100))
    with pytest.raises(BagClosedError, match="aborted"):
        bag.seal()


def test_write_batch_stops_at_the_first_invalid_message(tmp_path: Path) -> None:
    data = serialize_message(Float64MultiArray(data=[1.0]))
    bag = Rosbag2McapWriter(tmp_path / "many", compression="none")
    bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
    topics = ("/x", "/nope")
    with pytest.raises(UnknownTopicError, match="/nope"):  # given lengths: the same stop
        bag.write_batch(topics, [0, 1, 0], [1, 2, 3], [data] * 3,
                        np.full(3, len(data), dtype=np.int64))
    for bad_time in (-1, 1 << 63, 1.5):
        with pytest.raises(InvalidTimestampError):
            bag.write_batch(topics, [0, 0, 1], [4, bad_time, 5], [data] * 3)
    with pytest.raises(UnknownTopicError):  # the unknown topic comes first
        bag.write_batch(topics, [1, 0], [6, -1], [data] * 2)
    bag.write_batch(topics, [0], [True], [data])  # an int-like time, as write() accepts
    bag.write_batch(topics, [], [], [])
    with pytest.raises(IndexError):
        bag.write_batch(topics, [2], [7], [data])
    with pytest.raises(ValueError, match="2 messages"):
        bag.write_batch(topics, [0], [7, 8], [data, data])
    with pytest.raises(ValueError, match="1 messages need 1 lengths"):
        bag.write_batch(topics, [0], [7], [data], np.full(2, len(data), dtype=np.int64))
    assert bag.close().message_count == 5
    assert [m.log_time_ns for m in iter_bag_messages(tmp_path / "many")] == [1, 1, 4, 4, 4]


def test_existing_directory_rules(tmp_path: Path) -> None:
    data = serialize_message(Float64MultiArray(data=[2.0]))
    target = tmp_path / "again"
    with Rosbag2McapWriter(target) as bag:
        bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
        bag.write("/x", data, 1)
    with pytest.raises(BagExistsError):
        Rosbag2McapWriter(target)
    with Rosbag2McapWriter(target, overwrite=True) as bag:
        bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
        bag.write("/x", data, 7)
        bag.write("/x", data, 9)
    assert [m.log_time_ns for m in iter_bag_messages(target)] == [7, 9]
    (target / "notes.txt").write_text("keep me")
    with pytest.raises(BagExistsError, match=r"notes\.txt"):
        Rosbag2McapWriter(target, overwrite=True)
    assert (target / "notes.txt").read_text() == "keep me"
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    Rosbag2McapWriter(empty).close()  # an existing empty directory is fine


def test_empty_bag_metadata_matches_rosbag2_conventions(tmp_path: Path) -> None:
    bag = Rosbag2McapWriter(tmp_path / "empty", compression="none")
    meta = bag.close()
    assert (meta.starting_time_ns, meta.duration_ns, meta.message_count) == (INT64_MAX, 0, 0)
    text = (tmp_path / "empty" / "metadata.yaml").read_text()
    assert "\n  topics_with_message_count:\n    []\n" in text
    assert "\n  custom_data: ~\n" in text
    assert bag_is_complete(tmp_path / "empty")
    assert list(iter_bag_messages(tmp_path / "empty")) == []


def test_uncompressed_bag_reads_in_rosbags(tmp_path: Path) -> None:
    data = serialize_message(Float64MultiArray(data=[3.0, 4.0]))
    with Rosbag2McapWriter(tmp_path / "plain", compression="none") as bag:
        bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
        for k in range(10):
            bag.write("/x", data, 1_000 + k)
    with open(tmp_path / "plain" / "plain_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and {ci.compression for ci in summary.chunk_indexes} == {""}
    with RosbagsReader(tmp_path / "plain") as reader:
        msgs: list[Any] = [JAZZY.deserialize_cdr(raw, c.msgtype)
                           for c, _, raw in reader.messages()]
    assert [list(m.data) for m in msgs] == [[3.0, 4.0]] * 10



class _FullDisk(io.BufferedWriter):
    """A bag file on a disk that takes ``room`` more bytes, then fails."""

    room = 0

    def write(self, data: Any) -> int:
        if self.tell() + len(data) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


def _full_disk_open(room: int) -> Any:
    def opener(path: Path, mode: str) -> _FullDisk:
        stream = _FullDisk(io.FileIO(path, mode.replace("b", "")))
        stream.room = room
        return stream
    return opener


def _record_until_error(bag: Rosbag2McapWriter, n_batches: int
                        ) -> tuple[str, OSError | None]:
    """Batches of 50 messages of 200 bytes (several 1 kB chunks each), then close, until a
    call raises: (which call, its error), or ("closed", None)."""
    bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
    for k in range(n_batches):
        try:
            bag.write_batch(("/x",), np.zeros(50, dtype=np.intp),
                            np.arange(50 * k, 50 * k + 50, dtype=np.int64), [bytes(200)] * 50)
        except OSError as err:
            return "write_batch", err
    try:
        bag.close()
    except OSError as err:
        return "close", err
    return "closed", None


@pytest.mark.parametrize("background", [True, False])
@pytest.mark.parametrize("short_by", [0.99, 0.5, 10])
def test_a_full_disk_surfaces_as_the_oserror_of_write_batch_or_close(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, background: bool,
        short_by: float) -> None:
    """The recorder turns what write_batch raises into the trial's fault (an OSError:
    "OSError: No space left on device"); with the chunks written on the bag's thread it is
    still that OSError, from a later write_batch or from close, and abort() afterwards
    raises nothing and leaves no metadata.yaml (close already did, if close raised).
    ``short_by``: the disk lacks that share of the file (the first chunks fail) or that
    many bytes (only the footer fails)."""
    whole = Rosbag2McapWriter(tmp_path / "whole", chunk_size_bytes=1024, compression="none")
    assert _record_until_error(whole, n_batches=10) == ("closed", None)
    size = whole.mcap_path.stat().st_size
    before = threading.active_count()
    monkeypatch.setattr(bag_writer, "open", _full_disk_open(
        size - int(short_by if short_by > 1 else short_by * size)), raising=False)
    bag = Rosbag2McapWriter(tmp_path / "full", chunk_size_bytes=1024, compression="none",
                            background=background)
    where, error = _record_until_error(bag, n_batches=10)
    assert isinstance(error, OSError) and error.errno == errno.ENOSPC
    assert where == ("close" if short_by == 10 else "write_batch")
    bag.abort()
    assert not bag.is_open and not (tmp_path / "full" / "metadata.yaml").exists()
    assert not bag_is_complete(tmp_path / "full")
    with pytest.raises(BagClosedError):
        bag.write("/x", b"", 0)
    assert threading.active_count() == before


def test_opening_closing_and_aborting_many_bags_leaves_no_thread(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    before = threading.active_count()
    data = serialize_message(Float64MultiArray(data=[1.0] * 100))
    for k in range(30):
        with Rosbag2McapWriter(tmp_path / f"closed{k}", chunk_size_bytes=1024,
                               background=True) as bag:
            bag.add_topic("/x", F64_ARRAY, qos=QosDescription())
            for t in range(k):
                bag.write("/x", data, t)
        aborted = Rosbag2McapWriter(tmp_path / f"aborted{k}", chunk_size_bytes=1024,
                                    background=True)
        aborted.add_topic("/x", F64_ARRAY, qos=QosDescription())
        aborted.write_batch(("/x",), np.zeros(k, dtype=np.intp), np.arange(k),
                            [data] * k)
        aborted.abort()
        assert [m.log_time_ns for m in iter_bag_messages(tmp_path / f"aborted{k}",
                                                        require_complete=False)] == \
            list(range(k))
    with monkeypatch.context() as patched:
        patched.setattr(bag_writer, "open", _full_disk_open(3000), raising=False)
        for k in range(10):
            full = Rosbag2McapWriter(tmp_path / f"full{k}", chunk_size_bytes=1024,
                                     compression="none", background=True)
            _record_until_error(full, n_batches=20)
            full.abort()
    assert threading.active_count() == before


def test_write_thread_auto_means_more_than_one_core(monkeypatch: pytest.MonkeyPatch) -> None:
    for cores, expected in (({0}, False), ({0, 1}, True), ({3, 5, 7}, True)):
        monkeypatch.setattr(bag_writer.os, "sched_getaffinity", lambda _pid, c=cores: c)
        assert uses_write_thread("auto") is expected
        assert uses_write_thread("on") and not uses_write_thread("off")
    with pytest.raises(ValueError, match="write_thread = 'yes'"):
        uses_write_thread("yes")
