"""mbc_daq.bag.mcap_file: the MCAP writer writes byte for byte what the mcap library's own
writer writes for the same records, and the reader reads what mcap.reader reads.
"""

from __future__ import annotations

import errno
import io
import struct
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as LibraryMcapWriter

from mbc_daq.bag import BagFormatError
from mbc_daq.bag.mcap_file import Compression, McapFileReader, McapFileWriter
from tests.mbc_daq._bags import INT64_MAX, Recorded
from tests.strategies import ros_text


def test_mcap_is_chunked_zstd_with_chunk_and_message_indexes(recorded: Recorded) -> None:
    with open(recorded.bag_dir / "trial_m1_rz1_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert len(summary.chunk_indexes) > 3
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert sum(ci.compressed_size for ci in summary.chunk_indexes) < \
        sum(ci.uncompressed_size for ci in summary.chunk_indexes)
    stats = summary.statistics
    assert stats.message_count == len(recorded.sent)
    assert stats.message_start_time == min(s.log_time_ns for s in recorded.sent)
    assert stats.message_end_time == max(s.log_time_ns for s in recorded.sent)
    by_topic = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert by_topic == {t: sum(1 for s in recorded.sent if s.topic == t) for t in by_topic}
    assert len(summary.metadata_indexes) == 1 and summary.metadata_indexes[0].name == "rosbag2"


_LIBRARY_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                        "none": CompressionType.NONE}


def _library_writer(stream: io.BytesIO, *, chunk_size: int, compression: Compression
                    ) -> LibraryMcapWriter:
    """mcap.writer.Writer configured as Rosbag2McapWriter used it before it packed its own."""
    return LibraryMcapWriter(stream, chunk_size=chunk_size,
                             compression=_LIBRARY_COMPRESSION[compression],
                             index_types=IndexType.ALL, repeat_channels=True,
                             repeat_schemas=True, use_chunking=True, use_statistics=True,
                             use_summary_offsets=True, enable_crcs=True)


def _replay_through_library(mcap_bytes: bytes, *, chunk_size: int,
                            compression: Compression) -> bytes:
    """The data section's records in file order, fed to the mcap library's writer."""
    records = StreamReader(io.BytesIO(mcap_bytes), skip_magic=False).records
    header = next(r for r in records if not isinstance(r, bytes))
    out = io.BytesIO()
    writer = _library_writer(out, chunk_size=chunk_size, compression=compression)
    writer.start(profile=header.profile, library=header.library)  # type: ignore[attr-defined]
    for record in records:
        if isinstance(record, Schema):
            assert writer.register_schema(record.name, record.encoding, record.data) == \
                record.id
        elif isinstance(record, Channel):
            assert writer.register_channel(record.topic, record.message_encoding,
                                           record.schema_id, record.metadata) == record.id
        elif isinstance(record, Message):
            writer.add_message(record.channel_id, record.log_time, record.data,
                               record.publish_time, record.sequence)
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, record.metadata)
        elif isinstance(record, DataEnd):
            break
    writer.finish()  # type: ignore[no-untyped-call,unused-ignore]
    return out.getvalue()


def test_recorded_mcap_is_byte_identical_to_the_mcap_library_writer(recorded: Recorded) -> None:
    mcap_bytes = (recorded.bag_dir / "trial_m1_rz1_0.mcap").read_bytes()
    again = _replay_through_library(mcap_bytes, chunk_size=16 * 1024, compression="zstd")
    assert len(again) == len(mcap_bytes)
    assert again == mcap_bytes


_op = st.one_of(
    st.tuples(st.just("schema"), ros_text(max_size=12), st.binary(max_size=300)),
    st.tuples(st.just("channel"), ros_text(max_size=12),
              st.dictionaries(ros_text(max_size=8), ros_text(max_size=20), max_size=3)),
    st.tuples(st.just("metadata"), ros_text(max_size=8),
              st.dictionaries(ros_text(max_size=8), ros_text(max_size=40), max_size=3)),
    *[st.tuples(st.just("message"), st.integers(0, 7),
                st.integers(0, INT64_MAX), st.integers(0, INT64_MAX),
                st.integers(0, (1 << 32) - 1), st.binary(max_size=700))] * 6,
)


_Message = tuple[int, int, int, int, bytes]  # channel id, log time, publish time, sequence, data


def _records(ops: list[tuple[Any, ...]], batch: int) -> list[tuple[Any, ...]]:
    """The ops as records to add: schemas, channels and metadata as they are (the schema of a
    channel the last one before it), messages on channel 1 + k mod the channels so far (none
    before the first), consecutive ones in ("messages", [...]) batches of up to ``batch``."""
    out: list[tuple[Any, ...]] = []
    n_schemas = n_channels = 0
    for op in ops:
        if op[0] == "schema":
            n_schemas += 1
            out.append(op)
        elif op[0] == "channel":
            n_channels += 1
            out.append((*op, n_schemas))
        elif op[0] == "metadata":
            out.append(op)
        elif n_channels:
            _, channel, log_ns, pub_ns, sequence, data = op
            message: _Message = (1 + channel % n_channels, log_ns, pub_ns, sequence, data)
            if out and out[-1][0] == "messages" and len(out[-1][1]) < batch:
                out[-1][1].append(message)
            else:
                out.append(("messages", [message]))
    return out


def _ours(ops: list[tuple[Any, ...]], compression: Compression, chunk_size: int,
          batch: int = 1, *, background: bool = False, seal: bool = False,
          lengths: bool = False) -> bytes:
    """What McapFileWriter writes for the ops, the messages one by one (batch 1) or in
    batches of up to ``batch`` (add_messages, given the messages' ``lengths`` or not), on
    the caller's thread or its own; ``seal``: sealed after the last schema, channel or
    message, before the metadata records after them (as the analyzer seals a bag before it
    adds the record holding the RMS)."""
    out = io.BytesIO()
    mine = McapFileWriter(out, profile="ros2", library="test", chunk_size_bytes=chunk_size,
                          compression=compression, background=background)
    records = _records(ops, batch)
    tail = len(records)  # the trailing metadata records start here
    while tail and records[tail - 1][0] == "metadata":
        tail -= 1
    n_schemas = n_channels = 0
    for k, record in enumerate(records):
        if seal and k == tail:
            mine.seal()
        if record[0] == "schema":
            n_schemas += 1
            assert mine.add_schema(name=record[1], encoding="ros2msg", data=record[2]) == \
                n_schemas
        elif record[0] == "channel":
            n_channels += 1
            assert mine.add_channel(topic=record[1], message_encoding="cdr",
                                    schema_id=record[3], metadata=record[2]) == n_channels
        elif record[0] == "metadata":
            mine.add_metadata(record[1], record[2])
        elif batch == 1:
            [(channel_id, log_ns, pub_ns, sequence, data)] = record[1]
            mine.add_message(channel_id, log_ns, pub_ns, sequence, data)
        else:
            columns = list(zip(*record[1], strict=True))
            mine.add_messages(np.array(columns[0]), np.array(columns[1], dtype=np.uint64),
                              np.array(columns[2], dtype=np.uint64), np.array(columns[3]),
                              list(columns[4]), lengths=np.array(
                                  [len(d) for d in columns[4]], dtype=np.int64)
                              if lengths else None)
    if seal and tail == len(records):
        mine.seal()
    mine.finish()
    return out.getvalue()


def _theirs(ops: list[tuple[Any, ...]], compression: Compression, chunk_size: int) -> bytes:
    """What the mcap library's writer writes for the ops."""
    out = io.BytesIO()
    library = _library_writer(out, chunk_size=chunk_size, compression=compression)
    library.start(profile="ros2", library="test")
    for record in _records(ops, batch=1):
        if record[0] == "schema":
            library.register_schema(record[1], "ros2msg", record[2])
        elif record[0] == "channel":
            library.register_channel(record[1], "cdr", record[3], record[2])
        elif record[0] == "metadata":
            library.add_metadata(record[1], record[2])
        else:
            [(channel_id, log_ns, pub_ns, sequence, data)] = record[1]
            library.add_message(channel_id, log_ns, data, pub_ns, sequence)
    library.finish()  # type: ignore[no-untyped-call,unused-ignore]
    return out.getvalue()


def _assert_same_as_library(ops: list[tuple[Any, ...]], compression: Compression,
                            chunk_size: int, batch: int = 1, *, background: bool = False,
                            seal: bool = False, lengths: bool = False) -> None:
    assert _ours(ops, compression, chunk_size, batch, background=background, seal=seal,
                 lengths=lengths) == _theirs(ops, compression, chunk_size)


@settings(max_examples=100, suppress_health_check=[HealthCheck.too_slow])
@given(ops=st.lists(_op, max_size=120), compression=st.sampled_from(["zstd", "lz4", "none"]),
       chunk_size=st.integers(1, 6000), batch=st.sampled_from([1, 2, 7, 1000]),
       background=st.booleans(), seal=st.booleans(), lengths=st.booleans())
def test_mcap_file_writer_writes_what_the_mcap_library_writes(
        ops: list[tuple[Any, ...]], compression: Compression, chunk_size: int,
        batch: int, background: bool, seal: bool, lengths: bool) -> None:
    """Random interleavings of schemas, channels, messages (any log time order, channels
    with and without messages, several chunks, one chunk closing several times within a
    batch) and metadata records, the messages one by one or in batches (their lengths
    given or measured), written on the caller's thread or the writer's own, sealed before
    the trailing metadata or not."""
    _assert_same_as_library(ops, compression, chunk_size, batch, background=background,
                            seal=seal, lengths=lengths)


@pytest.mark.parametrize("background", [False, True])
def test_a_sealed_writer_refuses_more_records_and_still_finishes(background: bool) -> None:
    """After seal no schema, channel or message may be added (RuntimeError, nothing
    written); metadata still may, and finish writes the sealed chunk after it: every message
    is read back."""
    out = io.BytesIO()
    writer = McapFileWriter(out, profile="ros2", library="test", chunk_size_bytes=1024,
                            compression="zstd", background=background)
    schema = writer.add_schema(name="std_msgs/msg/String", encoding="ros2msg", data=b"")
    channel = writer.add_channel(topic="/a", message_encoding="cdr", schema_id=schema,
                                 metadata={})
    for k in range(30):
        writer.add_message(channel, k, k, k + 1, bytes([k]) * 90)
    writer.seal()
    writer.seal()
    for add in (lambda: writer.add_message(channel, 99, 99, 99, b"x"),
                lambda: writer.add_schema(name="b", encoding="ros2msg", data=b""),
                lambda: writer.add_channel(topic="/b", message_encoding="cdr",
                                           schema_id=schema, metadata={})):
        with pytest.raises(RuntimeError, match="sealed"):
            add()
    writer.add_metadata("rosbag2", {"k": "v"})
    writer.finish()
    assert writer.message_count == 30
    reader = make_reader(io.BytesIO(out.getvalue()))
    got = [(m.log_time, m.data) for _, _, m in reader.iter_messages()]
    assert got == [(k, bytes([k]) * 90) for k in range(30)]
    # the metadata record sits between the earlier chunks and the sealed one, as an
    # unsealed writer's would: added before the open chunk was written
    kinds = [type(r).__name__ for r in StreamReader(io.BytesIO(out.getvalue()),
                                                    emit_chunks=True).records]
    data_section = kinds[:kinds.index("DataEnd")]
    assert data_section.count("Metadata") == 1
    assert "Chunk" in data_section[:data_section.index("Metadata")]
    assert data_section[data_section.index("Metadata") + 1] == "Chunk"


@settings(max_examples=100, suppress_health_check=[HealthCheck.too_slow])
@given(ops=st.lists(_op, max_size=200), compression=st.sampled_from(["zstd", "lz4", "none"]),
       chunk_size=st.integers(1, 3000), batch=st.sampled_from([1, 3, 50, 1000]))
def test_the_background_writer_writes_what_the_synchronous_writer_writes(
        ops: list[tuple[Any, ...]], compression: Compression, chunk_size: int,
        batch: int) -> None:
    """Chunks compressed, checksummed and written on the writer's thread (several queued
    behind each other when the chunks are small), metadata records between them: every
    offset in the summary and every byte as the caller's thread writes them."""
    assert _ours(ops, compression, chunk_size, batch, background=True) == \
        _ours(ops, compression, chunk_size, batch, background=False)


@pytest.mark.parametrize("compression", ["zstd", "none"])
@pytest.mark.parametrize("last", ["message", "channel"])
@pytest.mark.parametrize("batch", [1, 3, 7])
def test_a_chunk_exactly_at_the_size_limit_stays_open_as_in_the_library(
        compression: Compression, last: str, batch: int) -> None:
    # channel records: 9 + 2 + 2 + (4 + 2) + (4 + 3) + 4 = 30 bytes; message records 100 bytes
    messages = [("message", 0, 10 * k, 10 * k, k, bytes(69)) for k in range(7)]
    ops: list[tuple[Any, ...]] = [("channel", "/a", {}), *messages[:3]]
    if last == "channel":  # the record that reaches the limit is a channel, not a message
        ops.append(("channel", "/b", {}))
    _assert_same_as_library([*ops, *messages[3:]], compression,
                            chunk_size=30 + 3 * 100 + (30 if last == "channel" else 0),
                            batch=batch)


_message_op = st.tuples(st.integers(0, 3), st.integers(0, 50), st.binary(max_size=40))


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(ops=st.lists(_message_op, max_size=150), n_channels=st.integers(1, 4),
       compression=st.sampled_from(["zstd", "lz4", "none"]), chunk_size=st.integers(1, 3000),
       message_indexes=st.booleans(), wanted=st.sets(st.integers(1, 4)),
       fixed_size=st.booleans())
def test_mcap_file_reader_reads_what_the_mcap_library_reads(
        tmp_path_factory: pytest.TempPathFactory, ops: list[tuple[int, int, bytes]],
        n_channels: int, compression: Compression, chunk_size: int, message_indexes: bool,
        wanted: set[int], fixed_size: bool) -> None:
    """Messages of any channels, log times with ties and out of order, several chunks, with
    and without message indexes: McapFileReader gives mcap.reader's messages in its order,
    and fixed_size_payloads the same bytes as one array (or None when lengths differ)."""
    path = tmp_path_factory.mktemp("mcap") / "random.mcap"
    with open(path, "wb") as stream:
        writer = LibraryMcapWriter(
            stream, chunk_size=chunk_size, compression=_LIBRARY_COMPRESSION[compression],
            index_types=IndexType.ALL if message_indexes else IndexType.CHUNK)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("pkg/msg/T", "ros2msg", b"float64 x")
        for k in range(n_channels):
            writer.register_channel(f"/t{k}", "cdr", schema, {"k": str(k)})
        for sequence, (channel, log_ns, data) in enumerate(ops):
            payload = data.ljust(40, b"\x01") if fixed_size else data
            writer.add_message(1 + channel % n_channels, log_ns, payload, log_ns, sequence)
        writer.finish()  # type: ignore[no-untyped-call,unused-ignore]
    topics = [f"/t{k - 1}" for k in sorted(wanted) if k <= n_channels]
    with open(path, "rb") as stream:
        library = make_reader(stream)
        expected = {order: [(c.id, m.log_time, m.data) for _, c, m in library.iter_messages(
            topics=topics, log_time_order=order)] for order in (True, False)}
    with McapFileReader(path) as reader:
        assert reader.message_count == sum(1 for _ in ops)
        assert reader.indexed
        ids = reader.channel_ids(topics)
        assert ids == {1 + k for k in range(n_channels) if f"/t{k}" in topics}
        for order in (True, False):
            got = reader.messages(ids, log_time_order=order)
            assert [(m.channel_id, m.log_time_ns, m.data) for m in got] == expected[order]
        for cid in ids:
            fixed = reader.fixed_size_payloads(cid)
            mine = [m for m in expected[True] if m[0] == cid]
            if fixed is None:  # chunks without message indexes, or lengths that differ
                assert not message_indexes or len({len(m[2]) for m in mine}) > 1
            else:
                times, rows = fixed
                assert times.tolist() == [m[1] for m in mine]
                assert [bytes(r) for r in rows] == [m[2] for m in mine]


def test_mcap_file_reader_refuses_what_is_not_a_finished_mcap_file(tmp_path: Path,
                                                                   recorded: Recorded) -> None:
    [mcap] = recorded.bag_dir.glob("*.mcap")
    data = mcap.read_bytes()
    cases = {"not an MCAP file": b"hello" + data[5:], "no footer magic": data[:-3],
             "truncated": data[:20], "no footer record": data[:-37] + bytes(29) + data[-8:],
             "points outside": data[:-37] + struct.pack("<BQQQI", 2, 20, 2 * len(data), 0, 0)
             + data[-8:]}
    for i, (words, content) in enumerate(cases.items()):
        bad = tmp_path / f"bad{i}.mcap"
        bad.write_bytes(content)
        with pytest.raises(BagFormatError, match=words):
            McapFileReader(bad)


def test_mcap_file_writer_time_range_and_count_cover_open_and_closed_chunks() -> None:
    writer = McapFileWriter(io.BytesIO(), profile="", library="", chunk_size_bytes=100,
                            compression="none")
    assert writer.time_range_ns() is None and writer.message_count == 0
    writer.add_channel(topic="/a", message_encoding="cdr", schema_id=0, metadata={})
    for log_ns in (50, 7, 900, 30):  # 31-byte records of 40 bytes of data: chunks of three
        writer.add_message(1, log_ns, log_ns, 1, bytes(40))
    assert writer.time_range_ns() == (7, 900) and writer.message_count == 4



class _FullDisk(io.BytesIO):
    """A stream that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, room: int) -> None:
        super().__init__()
        self.room = room

    def write(self, data: Any) -> int:
        if self.tell() + len(data) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


def _fill(writer: McapFileWriter, batches: int) -> BaseException | None:
    """Batches of 20 messages of 100 bytes (a 1 kB chunk closes at each), then finish; the
    error one of them raised, or None."""
    try:
        writer.add_channel(topic="/a", message_encoding="cdr", schema_id=0, metadata={})
        for k in range(batches):
            times = np.arange(20 * k, 20 * k + 20, dtype=np.uint64)
            writer.add_messages(np.ones(20, dtype=np.uint16), times, times,
                                np.arange(20), [bytes(100)] * 20)
        writer.finish()
    except (OSError, ValueError) as err:
        return err
    return None


@pytest.mark.parametrize("background", [True, False])
@pytest.mark.parametrize("room", [40, 1500, 9000, 30_000])
def test_a_failing_write_raises_its_error_by_the_next_add_or_finish(
        background: bool, room: int) -> None:
    """A full disk at the first chunk, a later one or the summary: on the writer's thread
    too the OSError itself reaches the caller (by finish at the latest), every add after it
    raises it again, and close() then stops the thread without raising."""
    before = threading.active_count()
    stream = _FullDisk(room)
    writer = McapFileWriter(stream, profile="", library="", chunk_size_bytes=1024,
                            compression="none", background=background)
    error = _fill(writer, batches=20)
    assert isinstance(error, OSError) and error.errno == errno.ENOSPC
    assert len(stream.getvalue()) <= room
    times = np.zeros(1, dtype=np.uint64)
    with pytest.raises(OSError) as again:
        writer.add_messages(np.ones(1), times, times, np.ones(1), [b"x"])
    assert again.value is error
    assert writer.settle() is error
    writer.close()
    assert threading.active_count() == before


def test_a_closed_stream_raises_the_same_error_on_the_writers_thread() -> None:
    errors = []
    for background in (True, False):
        stream = io.BytesIO()
        writer = McapFileWriter(stream, profile="", library="", chunk_size_bytes=1024,
                                compression="zstd", background=background)
        stream.close()
        errors.append(_fill(writer, batches=3))
        writer.close()
    assert all(isinstance(e, ValueError) for e in errors)
    assert len({str(e) for e in errors}) == 1
