"""McapFileWriter and McapFileReader: a rosbag2 bag's MCAP file, at the analyzer's message rate.

The analyzer records ~7 messages per control tick. ``mcap.writer.Writer`` builds each message
as a dataclass and serialises it field by field through a BytesIO (~7 µs a message on the
project's 2-core machine, with Rosbag2McapWriter around it); here a batch of messages is
packed at once (:meth:`McapFileWriter.add_messages`): the 31-byte record headers as one numpy
structured array, joined with the messages' bytes into the open chunk, the chunk boundaries
found on the cumulative record lengths, and the message indexes kept as arrays (log time,
offset in the chunk) and written per channel when the chunk closes.

The file is byte for byte what ``mcap.writer.Writer`` (mcap-python 1.6) writes when configured
as :class:`mbc_daq.bag.writer.Rosbag2McapWriter` used it: chunked (a chunk is closed as soon as
its uncompressed records exceed ``chunk_size_bytes``; schemas and channels are written into the
open chunk, so they reach the data section with the first message after them), message indexes
after each chunk, no data-section CRC, a metadata record written where the data section stands
when it is added (before the chunk still open), and a summary with the schemas, channels,
statistics, chunk indexes, an empty attachment index group, metadata indexes and summary
offsets, with its CRC in the footer. tests/mbc_daq/test_bag_mcap_file.py compares the two
writers' files for random messages.

Threads. With ``background=True`` a closed chunk's zstd/lz4 compression, CRC and writes run on
a thread of the writer's own (:class:`mbc_daq.core.write_queue.WriteQueue`), and so does every
record written after it (message indexes, metadata records, data end, summary, footer), one
job at a time in the order added: the caller's thread packs records and message indexes (what
does not depend on where a chunk lands in the file), the job writes them and keeps the write
offset, the chunk and metadata indexes (what does), and the summary is built from those by
the last job. At most two closed chunks wait; :meth:`McapFileWriter.finish` returns once the
file is written and the thread has ended. The calls themselves are not thread-safe:
Rosbag2McapWriter serialises them.

Reading. ``mcap.reader`` parses every record of every chunk it opens as a dataclass through a
Python byte stream (~0.5 µs a field): re-analysing a sweep spent most of its time there, on
the ~27 000 messages of a bag of which it needed the ~2 500 of one topic.
:class:`McapFileReader` reads a finished file by its summary instead: the chunk indexes say
which chunks hold a channel and where that chunk's message index lies, the message index
gives each message's offset in the decompressed chunk, and a message is then one slice of
those bytes. Chunks without message indexes (other writers may omit them) are scanned record
by record. The order is ``mcap.reader``'s: by log time, ties in file order (chunk offset,
then position in the chunk), or file order. Like ``mcap.reader``'s default it does not check
CRCs. tests/mbc_daq/test_bag_mcap_file.py compares its messages with ``mcap.reader``'s.

Longer than the house's ~400 lines on purpose: the writer and the reader are the two sides of
one record layout (opcodes, record framing, chunk and message indexes, summary offsets), which
is written here once and read back by the same constants; a split would put that layout in a
third module both depend on, for no reader's benefit.
"""

from __future__ import annotations

import functools
import mmap
import os
import struct
import zlib
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import IO, Literal, NamedTuple, Self, cast

import numpy as np
import numpy.typing as npt

from mbc_daq.bag.errors import BagFormatError
from mbc_daq.core.write_queue import WriteQueue

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_U16Array = npt.NDArray[np.uint16]
_U64Array = npt.NDArray[np.uint64]
_I64Array = npt.NDArray[np.int64]

MESSAGE_HEADER_BYTES = 2 + 4 + 8 + 8
"""channel id, sequence, log time, publish time: the Message record's body before its data."""

Compression = Literal["zstd", "lz4", "none"]

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<BQHIQQ")  # record header, channel, sequence, log, publish time
_MESSAGE_ARRAY = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel_id", "<u2"),
                           ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")])
"""_MESSAGE as a packed numpy record, to pack a batch's headers at once."""
_MESSAGE_BYTES = np.dtype((np.void, _MESSAGE.size))
assert _MESSAGE_ARRAY.itemsize == _MESSAGE.size
_MESSAGE_INDEX = struct.Struct("<BQHI")  # record header, channel, entries' byte length
_CHUNK = struct.Struct("<BQQQQI")  # record header, start, end, uncompressed size, its CRC
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_ID_U64 = struct.Struct("<HQ")
_STATISTICS = struct.Struct("<BQQHIIIIQQI")
_SUMMARY_OFFSET = struct.Struct("<BQBQQ")
_FOOTER_HEAD = struct.Struct("<BQQQ")
_FOOTER = struct.Struct("<BQQQI")  # record header, summary start, summary offset start, CRC
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")  # times, chunk offset, length, offsets' length
_CHUNK_FIELDS = struct.Struct("<QQQI")  # a chunk's times, uncompressed size and CRC
_MESSAGE_HEAD = struct.Struct("<BQHIQ")  # record header, channel, sequence, log time


def _string(text: str) -> bytes:
    data = text.encode()
    return _U32.pack(len(data)) + data


def _map(entries: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in entries.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


def _decompressor(compression: str) -> Callable[[bytes | memoryview, int], bytes] | None:
    """The decompressing function (data, uncompressed size) of a chunk compression string."""
    if compression == "zstd":
        import zstandard

        zstd = zstandard.ZstdDecompressor()

        def unzstd(data: bytes | memoryview, size: int) -> bytes:
            return zstd.decompress(data, max_output_size=size)
        return unzstd
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped,unused-ignore]

        def unlz4(data: bytes | memoryview, size: int) -> bytes:
            out: bytes = lz4.frame.decompress(data)
            return out
        return unlz4
    if compression == "":
        return None
    raise BagFormatError(f"chunk compression {compression!r} is not one of zstd, lz4 or none")


def _compressor(compression: Compression
                ) -> tuple[bytes, Callable[[bytearray], bytes] | None]:
    """(the chunk's compression string, the compressing function) as mcap-python uses them."""
    if compression == "zstd":
        import zstandard

        return b"zstd", zstandard.ZstdCompressor(level=3).compress
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped,unused-ignore]

        compress: Callable[[bytearray], bytes] = lz4.frame.compress
        return b"lz4", compress
    if compression == "none":
        return b"", None
    raise ValueError(f"compression = {compression!r} must be one of zstd, lz4, none")


@dataclass(eq=False)
class _ClosedChunk:
    """A closed chunk on its way to the file: its records and what was made of them where it
    closed; ``packed`` (its compressed records and their CRC) once a job has made it."""

    records: bytearray
    start_ns: int
    end_ns: int
    message_indexes: bytes
    offsets: tuple[tuple[int, int], ...]
    """Each channel's message index, from the end of the chunk."""
    packed: tuple[bytes | bytearray, int] | None = None


@dataclass(frozen=True)
class _ChunkIndex:
    start_ns: int
    end_ns: int
    offset: int
    length: int
    message_index_offsets: tuple[tuple[int, int], ...]
    message_index_length: int
    compressed_size: int
    uncompressed_size: int


class McapFileWriter:
    """Writes one MCAP file to ``stream`` (positioned at its start): header at construction,
    :meth:`finish` for the summary and footer. Records are numbered from 1 in the order
    added; ``chunk_size_bytes`` bounds a chunk's uncompressed records as described above.

    ``background``: a closed chunk's compression, CRC and writes, and every record after it
    (message indexes, metadata, data end, summary, footer), run in that order on a thread of
    this writer's (:class:`mbc_daq.core.write_queue.WriteQueue`, at most two closed chunks
    waiting), which :meth:`finish` and :meth:`close` stop; otherwise on the caller's thread.
    The same bytes either way. A write that failed on the thread raises its own exception
    (OSError, or ValueError for a closed stream) from the next add or :meth:`finish`; the
    records added after it are not written.

    :meth:`seal` ends the messages ahead of :meth:`finish`: the open chunk's compression
    starts then (on the thread, beside the caller's own work), the chunk is still written
    where finish writes it, after any metadata added in between: the same file."""

    def __init__(self, stream: IO[bytes], *, profile: str, library: str,
                 chunk_size_bytes: int, compression: Compression,
                 background: bool = False) -> None:
        compression_name, compress = _compressor(compression)
        self._chunk_size = chunk_size_bytes
        self._chunk = bytearray()
        self._index: list[tuple[_U16Array, _U64Array, _I64Array]] = []
        """(channel ids, log times, offsets in the chunk) of the open chunk's messages, in
        runs in the order added."""
        self._index_count = 0
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        """Messages per channel of the closed chunks, in the order channels first had one."""
        self._start_ns: int | None = None
        self._end_ns = 0
        header = MAGIC + _record(OP_HEADER, _string(profile) + _string(library))
        stream.write(header)
        self._file = _DataSection(stream, offset=len(header), compression_name=compression_name,
                                  compress=compress)
        """Where the records go: touched only by the queue's jobs (see _DataSection)."""
        self._queue = WriteQueue(threaded=background, name="mcap-writer")
        self._is_sealed = False
        self._sealed: _ClosedChunk | None = None
        """The chunk seal closed, until finish writes it."""

    # -- records -------------------------------------------------------------------------------

    def add_schema(self, *, name: str, encoding: str, data: bytes) -> int:
        """A schema record (into the open chunk); its id."""
        self._require_unsealed()
        schema_id = len(self._schemas) + 1
        record = _record(OP_SCHEMA, _U16.pack(schema_id) + _string(name) + _string(encoding)
                         + _U32.pack(len(data)) + data)
        self._schemas.append(record)
        self._add_to_chunk(record)
        return schema_id

    def add_channel(self, *, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str]) -> int:
        """A channel record (into the open chunk); its id."""
        self._require_unsealed()
        channel_id = len(self._channels) + 1
        record = _record(OP_CHANNEL, _U16.pack(channel_id) + _U16.pack(schema_id)
                         + _string(topic) + _string(message_encoding) + _map(metadata))
        self._channels.append(record)
        self._add_to_chunk(record)
        return channel_id

    def add_message(self, channel_id: int, log_time_ns: int, publish_time_ns: int,
                    sequence: int, data: bytes) -> None:
        """One message record appended to the open chunk (:meth:`add_messages` of one)."""
        self.add_messages(np.array([channel_id]), np.array([log_time_ns], dtype=np.uint64),
                          np.array([publish_time_ns], dtype=np.uint64), np.array([sequence]),
                          [data])

    def add_messages(self, channel_ids: npt.ArrayLike, log_time_ns: npt.ArrayLike,
                     publish_time_ns: npt.ArrayLike, sequences: npt.ArrayLike,
                     data: Sequence[bytes], *,
                     lengths: npt.NDArray[np.int64] | None = None) -> None:
        """Message records appended in the order given, message k being ``data[k]`` on
        channel ``channel_ids[k]`` (the hot path: one numpy pass per batch), each field an
        integer its record field holds (the caller checks; ``lengths``, if given, is
        ``len(data[k])`` of each, else measured here). The same bytes as adding them one by
        one: a chunk closes right after the record that takes it past the size."""
        self._require_unsealed()
        n = len(data)
        if n == 0:
            return
        lengths = (np.fromiter(map(len, data), dtype=np.int64, count=n) if lengths is None
                   else lengths) + _MESSAGE.size
        head = np.empty(n, dtype=_MESSAGE_ARRAY)
        head["opcode"] = OP_MESSAGE
        head["length"] = lengths - _RECORD.size
        head["channel_id"] = channel_ids
        head["sequence"] = sequences
        head["log_time"] = log_time_ns
        head["publish_time"] = publish_time_ns
        parts: list[bytes] = [b""] * (2 * n)
        parts[0::2] = cast(list[bytes], head.view(_MESSAGE_BYTES).tolist())
        parts[1::2] = data
        ends = np.cumsum(lengths)
        at = done = 0  # messages, and their bytes, already in a chunk
        while at < n:
            chunk = self._chunk
            # the first record that takes the chunk past its size closes it
            past = int(np.searchsorted(ends, done + self._chunk_size - len(chunk), "right"))
            stop = min(max(past, at) + 1, n)
            whole = stop - at == n
            starts = (ends if whole else ends[at:stop]) - (lengths if whole else
                                                           lengths[at:stop])
            self._index.append((head["channel_id"][at:stop], head["log_time"][at:stop],
                                starts + (len(chunk) - done)))
            self._index_count += stop - at
            chunk += b"".join(parts if whole else parts[2 * at:2 * stop])
            at, done = stop, int(ends[stop - 1])
            if len(chunk) > self._chunk_size:
                self._close_chunk()

    def add_metadata(self, name: str, entries: Mapping[str, str]) -> None:
        """A metadata record, written where the data section stands (the open chunk
        follows it), and indexed in the summary."""
        record = _record(OP_METADATA, _string(name) + _map(entries))
        self._queue.submit(functools.partial(self._file.write_metadata, record, name))

    def seal(self) -> None:
        """No more schemas, channels or messages (RuntimeError after): the open chunk is
        closed and its compression and CRC queued now, so that they run while the caller
        does what :meth:`finish` must wait for (the analyzer: the trial's RMS, which the
        metadata record holds). The chunk is written by finish, after the metadata added
        before it, where an unsealed finish would write it: the same file. Idempotent;
        nothing is queued for an empty chunk."""
        self._queue.check()
        if self._is_sealed:
            return
        self._is_sealed = True
        self._sealed = self._cut_chunk()
        if self._sealed is not None:
            self._queue.submit(functools.partial(self._file.pack_chunk, self._sealed))

    def finish(self) -> None:
        """Close the open chunk (write the sealed one), then data end, summary, footer and
        the closing magic; returns when every record is written and the thread is stopped,
        raising the exception of a write that failed."""
        try:
            if self._sealed is not None:
                sealed, self._sealed = self._sealed, None
                self._queue.submit(functools.partial(self._file.write_chunk, sealed))
            else:
                self._close_chunk()
            counts = dict(self._channel_counts)
            self._queue.submit(functools.partial(
                self._file.write_summary, tuple(self._schemas), tuple(self._channels), counts,
                0 if self._start_ns is None else self._start_ns, self._end_ns))
            self._queue.drain()
        finally:
            self._queue.close()

    def settle(self) -> BaseException | None:
        """Wait for the records added so far to be written; the exception of a write that
        failed (not raised), or None."""
        try:
            self._queue.drain()
        except BaseException as err:  # what the failed job raised: returned, as documented
            return err
        return None

    def close(self) -> None:
        """Stop writing: wait for the writes queued (none after one that failed) and stop
        the thread, raising nothing; without :meth:`finish` first the file has no summary.
        Idempotent."""
        self._queue.close()

    # -- what has been written -------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        return sum(self._channel_counts.values()) + self._index_count

    def time_range_ns(self) -> tuple[int, int] | None:
        """(earliest, latest) log time of the messages so far; None before the first."""
        start, end = self._start_ns, self._end_ns
        if self._index:
            times = np.concatenate([log for _, log, _ in self._index])
            low = int(times.min())
            start = low if start is None else min(start, low)
            end = max(end, int(times.max()))
        return None if start is None else (start, end)

    # -- internals -----------------------------------------------------------------------------

    def _add_to_chunk(self, record: bytes) -> None:
        self._chunk += record
        if len(self._chunk) > self._chunk_size:
            self._close_chunk()

    def _require_unsealed(self) -> None:
        self._queue.check()
        if self._is_sealed:
            raise RuntimeError("the MCAP file is sealed: no records may be added before "
                               "finish")

    def _close_chunk(self) -> None:
        """Hand the open chunk and its message indexes to the queue (see _cut_chunk)."""
        closed = self._cut_chunk()
        if closed is not None:
            self._queue.submit(functools.partial(self._file.write_chunk, closed))

    def _cut_chunk(self) -> _ClosedChunk | None:
        """The open chunk closed, a new one opened; None for a chunk without messages,
        which is dropped (with any schema or channel records in it: they are repeated in
        the summary). What does not depend on where the chunk lands in the file (times,
        counts, the message index records) is made here; the rest by the jobs."""
        if not self._index:
            return None
        channel = np.concatenate([c for c, _, _ in self._index])
        log = np.concatenate([t for _, t, _ in self._index])
        at = np.concatenate([a for _, _, a in self._index])
        records = self._chunk  # compressed, checksummed and written as it is: no copy
        start_ns, end_ns = int(log.min()), int(log.max())
        # each channel's (log time, offset) pairs in the order added, the channels in the
        # order of their first message in the chunk
        by_channel = np.argsort(channel, kind="stable")
        entries = np.empty((channel.size, 2), dtype="<u8")
        entries[:, 0] = log[by_channel]
        entries[:, 1] = at[by_channel]
        # the channels' runs in that order (np.unique would sort the channels again): where
        # each starts, its channel, and (stable) the position of its first message
        grouped = channel[by_channel]
        starts = np.flatnonzero(np.concatenate(([True], grouped[1:] != grouped[:-1])))
        ends = np.append(starts[1:], channel.size).tolist()
        ids, first = grouped[starts].tolist(), by_channel[starts]
        message_indexes = bytearray()
        offsets: list[tuple[int, int]] = []  # (channel, offset after the chunk)
        channel_counts = self._channel_counts
        for k in np.argsort(first).tolist():
            channel_id, end = ids[k], ends[k]
            count = end - int(starts[k])
            offsets.append((channel_id, len(message_indexes)))
            message_indexes += _MESSAGE_INDEX.pack(OP_MESSAGE_INDEX, 6 + 16 * count,
                                                   channel_id, 16 * count)
            message_indexes += entries[end - count:end].tobytes()
            channel_counts[channel_id] = channel_counts.get(channel_id, 0) + count
        self._start_ns = start_ns if self._start_ns is None else min(self._start_ns, start_ns)
        self._end_ns = max(self._end_ns, end_ns)
        self._chunk = bytearray()  # the jobs own the closed chunk's bytes from here
        self._index = []
        self._index_count = 0
        return _ClosedChunk(records=records, start_ns=start_ns, end_ns=end_ns,
                            message_indexes=bytes(message_indexes), offsets=tuple(offsets))


class _DataSection:
    """The file's side of McapFileWriter: the stream, the write offset and what the summary
    indexes by offset (chunk and metadata indexes). Its methods are the write queue's jobs,
    so they run one at a time in the order queued, and nothing else reads its state until
    the queue has drained."""

    def __init__(self, stream: IO[bytes], *, offset: int, compression_name: bytes,
                 compress: Callable[[bytearray], bytes] | None) -> None:
        self._stream = stream
        self._offset = offset
        self._compression_name = compression_name
        self._compress = compress
        self._chunk_indexes: list[_ChunkIndex] = []
        self._metadata_indexes: list[tuple[int, int, str]] = []

    def pack_chunk(self, chunk: _ClosedChunk) -> None:
        """The chunk's compressed records and their CRC (where it lands does not matter)."""
        records = chunk.records
        compressed = records if self._compress is None else self._compress(records)
        chunk.packed = (compressed, zlib.crc32(records))

    def write_chunk(self, chunk: _ClosedChunk) -> None:
        """A chunk record of the chunk's records (packed now unless already), then its
        message indexes."""
        if chunk.packed is None:
            self.pack_chunk(chunk)
        assert chunk.packed is not None
        compressed, crc = chunk.packed
        records, message_indexes = chunk.records, chunk.message_indexes
        name = self._compression_name
        body_tail = _U32.pack(len(name)) + name + _U64.pack(len(compressed))
        head = _CHUNK.pack(OP_CHUNK, 8 + 8 + 8 + 4 + len(body_tail) + len(compressed),
                           chunk.start_ns, chunk.end_ns, len(records), crc) + body_tail
        chunk_offset = self._offset
        self._write(head)
        self._write(compressed)
        index_offset = self._offset
        self._write(message_indexes)
        self._chunk_indexes.append(_ChunkIndex(
            start_ns=chunk.start_ns, end_ns=chunk.end_ns, offset=chunk_offset,
            length=len(head) + len(compressed),
            message_index_offsets=tuple((cid, index_offset + at) for cid, at in chunk.offsets),
            message_index_length=len(message_indexes), compressed_size=len(compressed),
            uncompressed_size=len(records)))

    def write_metadata(self, record: bytes, name: str) -> None:
        self._metadata_indexes.append((self._offset, len(record), name))
        self._write(record)

    def write_summary(self, schemas: tuple[bytes, ...], channels: tuple[bytes, ...],
                      channel_counts: Mapping[int, int], start_ns: int, end_ns: int) -> None:
        """Data end, summary, footer and the closing magic."""
        self._write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self._offset
        summary = bytearray()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: Sequence[bytes]) -> None:
            start = len(summary)
            for record in records:
                summary.extend(record)
            groups.append((opcode, summary_start + start, len(summary) - start))

        statistics = _STATISTICS.pack(
            OP_STATISTICS, 8 + 2 + 4 * 4 + 8 + 8 + 4 + 10 * len(channel_counts),
            sum(channel_counts.values()), len(schemas), len(channels), 0,
            len(self._metadata_indexes), len(self._chunk_indexes), start_ns, end_ns,
            10 * len(channel_counts))
        group(OP_SCHEMA, schemas)
        group(OP_CHANNEL, channels)
        group(OP_STATISTICS, [statistics + b"".join(
            _ID_U64.pack(cid, n) for cid, n in channel_counts.items())])
        group(OP_CHUNK_INDEX, [_chunk_index_record(c, self._compression_name)
                               for c in self._chunk_indexes])
        group(OP_ATTACHMENT_INDEX, [])
        group(OP_METADATA_INDEX, [
            _record(OP_METADATA_INDEX, _U64.pack(offset) + _U64.pack(length) + _string(name))
            for offset, length, name in self._metadata_indexes])
        summary_offset_start = summary_start + len(summary)
        for opcode, start, length in groups:
            summary += _SUMMARY_OFFSET.pack(OP_SUMMARY_OFFSET, 17, opcode, start, length)
        footer_head = _FOOTER_HEAD.pack(OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(bytes(summary) + footer_head + _U32.pack(crc) + MAGIC)

    def _write(self, data: bytes | bytearray) -> None:
        self._stream.write(data)
        self._offset += len(data)


# -- reading ---------------------------------------------------------------------------------

class McapSchema(NamedTuple):
    """A schema's id and names (its definition text is not read)."""

    id: int
    name: str
    encoding: str


class McapChannel(NamedTuple):
    """A channel's ids, topic and encoding (its metadata map is not read)."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str


class McapMessage(NamedTuple):
    """One message: its channel, log time (ns) and bytes."""

    channel_id: int
    log_time_ns: int
    data: bytes


class _Fields:
    """Little-endian fields read one after another from a buffer (bounds checked)."""

    def __init__(self, buf: bytes | memoryview | mmap.mmap, start: int, end: int) -> None:
        self.buf, self.at, self.end = buf, start, end

    def take(self, fmt: struct.Struct) -> tuple[int, ...]:
        if self.at + fmt.size > self.end:
            raise BagFormatError("MCAP record is shorter than its fields")
        values = fmt.unpack_from(self.buf, self.at)
        self.at += fmt.size
        return values

    def u16(self) -> int:
        return self.take(_U16)[0]

    def u32(self) -> int:
        return self.take(_U32)[0]

    def u64(self) -> int:
        return self.take(_U64)[0]

    def raw(self, length: int) -> bytes:
        if self.at + length > self.end:
            raise BagFormatError("MCAP record is shorter than its fields")
        out = bytes(self.buf[self.at:self.at + length])
        self.at += length
        return out

    def string(self) -> str:
        return self.raw(self.u32()).decode()


def _records(buf: bytes | memoryview | mmap.mmap, start: int, end: int
             ) -> list[tuple[int, int, int]]:
    """(opcode, body start, body end) of the records in buf[start:end]."""
    out = []
    at = start
    while at < end:
        if at + _RECORD.size > end:
            raise BagFormatError(f"MCAP record header at byte {at} is cut short")
        opcode, length = _RECORD.unpack_from(buf, at)
        body = at + _RECORD.size
        if body + length > end:
            raise BagFormatError(f"MCAP record at byte {at} ({length} bytes) runs past its "
                                 "section")
        out.append((opcode, body, body + length))
        at = body + length
    return out


class McapFileReader:
    """A finished MCAP file read by its summary (see the module doc); raises BagFormatError
    (or OSError) when the file is not a finished MCAP file: no magic at either end, no
    footer or summary, or no statistics record in the summary.

    ``indexed`` is False when the summary has no chunk indexes (an unchunked file, or a
    writer that indexes nothing): then :meth:`messages` cannot be used.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        with open(path, "rb") as stream:
            if stream.read(len(MAGIC)) != MAGIC:
                raise BagFormatError("not an MCAP file (bad leading magic)")
            size = os.fstat(stream.fileno()).st_size
            if size < 2 * len(MAGIC) + _FOOTER.size:
                raise BagFormatError("MCAP file is truncated")
            self._buf = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            self._read_summary(size)
        except BaseException:
            self.close()
            raise

    def _read_summary(self, size: int) -> None:
        buf = self._buf
        if buf[size - len(MAGIC):] != MAGIC:
            raise BagFormatError("MCAP file has no footer magic: writing was interrupted")
        footer_at = size - len(MAGIC) - _FOOTER.size
        opcode, length, summary_start, summary_offset_start, _ = _FOOTER.unpack_from(
            buf, footer_at)
        if opcode != OP_FOOTER or length != _FOOTER.size - _RECORD.size:
            raise BagFormatError("MCAP file has no footer record before its closing magic")
        if summary_start == 0:
            raise BagFormatError("MCAP file has no summary section")
        summary_end = summary_offset_start or footer_at
        if not len(MAGIC) <= summary_start <= summary_end <= footer_at:
            raise BagFormatError("MCAP footer points outside the file")
        self.schemas: dict[int, McapSchema] = {}
        self.channels: dict[int, McapChannel] = {}
        self._chunks: list[tuple[int, int, dict[int, int], str, int]] = []
        """(chunk offset, chunk length, channel → message index offset, compression,
        uncompressed size) per chunk index, in file order."""
        statistics: int | None = None
        for opcode, start, end in _records(buf, summary_start, summary_end):
            f = _Fields(buf, start, end)
            if opcode == OP_SCHEMA:
                sid = f.u16()
                self.schemas[sid] = McapSchema(sid, f.string(), f.string())
            elif opcode == OP_CHANNEL:
                cid, sid = f.u16(), f.u16()
                self.channels[cid] = McapChannel(cid, sid, f.string(), f.string())
            elif opcode == OP_STATISTICS:
                statistics = f.u64()
            elif opcode == OP_CHUNK_INDEX:
                _, _, offset, chunk_length, map_length = f.take(_CHUNK_INDEX_HEAD)
                stop = f.at + map_length
                index_offsets: dict[int, int] = {}
                while f.at < stop:
                    cid = f.u16()
                    index_offsets[cid] = f.u64()
                f.u64()  # message index length
                compression = f.string()
                f.u64()  # compressed size
                uncompressed = f.u64()
                if offset + chunk_length > summary_start:
                    raise BagFormatError(f"MCAP chunk index points past the data section "
                                         f"(chunk at byte {offset})")
                self._chunks.append((offset, chunk_length, index_offsets, compression,
                                     uncompressed))
        if statistics is None:
            raise BagFormatError("MCAP file has no summary statistics")
        self.message_count: int = statistics
        self._chunks.sort(key=lambda c: c[0])
        self.indexed: bool = bool(self._chunks) or statistics == 0

    def close(self) -> None:
        self._buf.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def channel_ids(self, topics: Collection[str] | None) -> set[int]:
        """The ids of the channels of these topics (every channel for None)."""
        return {c.id for c in self.channels.values() if topics is None or c.topic in topics}

    def messages(self, channel_ids: Collection[int], *, log_time_order: bool = True
                 ) -> list[McapMessage]:
        """Every message of these channels, by log time (ties in file order) or in file
        order; only the chunks that hold them are decompressed."""
        if not self.indexed:
            raise BagFormatError("MCAP file has no chunk indexes to read messages by")
        wanted = frozenset(channel_ids)
        found: list[tuple[int, int, int, McapMessage]] = []
        for offset, length, index_offsets, compression, size in self._chunks:
            if index_offsets and wanted.isdisjoint(index_offsets):
                continue
            records = self._chunk_records(offset, length, compression, size)
            if index_offsets:
                for cid in wanted.intersection(index_offsets):
                    for log_time, at in self._message_index(index_offsets[cid], cid):
                        found.append((log_time, offset, at,
                                      _message_at(records, at, cid, log_time)))
            else:
                for at, message in _scan_chunk(records, wanted):
                    found.append((message.log_time_ns, offset, at, message))
        if log_time_order:
            found.sort(key=lambda item: (item[0], item[1], item[2]))
        else:
            found.sort(key=lambda item: (item[1], item[2]))
        return [item[3] for item in found]

    def fixed_size_payloads(self, channel_id: int
                            ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]] | None:
        """(log times, n × L bytes) of a channel's messages, in :meth:`messages`' log time
        order, when all n have the same length L and every chunk has message indexes (None
        otherwise: use :meth:`messages`). The messages are cut out of the chunks by array
        indexing, with no Python work per message."""
        if not self.indexed:
            return None
        times, chunk_at, record_at, rows = [], [], [], []
        width: int | None = None
        for offset, length, index_offsets, compression, size in self._chunks:
            if not index_offsets:
                return None
            if channel_id not in index_offsets:
                continue
            log, at = self._message_index_array(index_offsets[channel_id], channel_id)
            if at.size == 0:
                continue
            records = np.frombuffer(self._chunk_records(offset, length, compression, size),
                                    dtype=np.uint8)
            if int(at.max()) + _MESSAGE.size > records.size:
                raise BagFormatError(f"MCAP message index points past its chunk (chunk at "
                                     f"byte {offset})")
            head = records[at[:, None] + np.arange(_MESSAGE.size)]
            record_length = head[:, 1:9].copy().view("<u8")[:, 0]
            if (np.any(head[:, 0] != OP_MESSAGE)
                    or np.any(record_length < MESSAGE_HEADER_BYTES)
                    or np.any(record_length > records.size)
                    or np.any(head[:, 9:11].copy().view("<u2")[:, 0] != channel_id)
                    or np.any(head[:, 15:23].copy().view("<u8")[:, 0] != log)
                    or np.any(at + _RECORD.size + record_length.astype(np.int64)
                              > records.size)):
                raise BagFormatError(f"MCAP message index of channel {channel_id} (chunk at "
                                     f"byte {offset}) does not point at its messages")
            lengths = record_length.astype(np.int64) - MESSAGE_HEADER_BYTES
            if width is None:
                width = int(lengths[0])
            if np.any(lengths != width):
                return None
            rows.append(records[(at + _MESSAGE.size)[:, None] + np.arange(width)])
            times.append(log)
            chunk_at.append(np.full(at.size, offset, dtype=np.int64))
            record_at.append(at)
        if width is None:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 0), dtype=np.uint8)
        log_times = np.concatenate(times)
        order = np.lexsort((np.concatenate(record_at), np.concatenate(chunk_at), log_times))
        return log_times[order].astype(np.int64), np.concatenate(rows)[order]

    def _message_index_array(self, at: int, channel_id: int
                             ) -> tuple[npt.NDArray[np.uint64], npt.NDArray[np.int64]]:
        """:meth:`_message_index` as arrays (log times, offsets in the chunk)."""
        opcode, length = _RECORD.unpack_from(self._buf, at)
        f = _Fields(self._buf, at + _RECORD.size, at + _RECORD.size + length)
        if opcode != OP_MESSAGE_INDEX or f.u16() != channel_id:
            raise BagFormatError(f"MCAP message index of channel {channel_id} expected at "
                                 f"byte {at}")
        n = f.u32()
        if n % 16 or f.at + n > f.end:
            raise BagFormatError(f"MCAP message index at byte {at} is malformed")
        pairs = np.frombuffer(f.raw(n), dtype="<u8").reshape(-1, 2)
        return pairs[:, 0].astype(np.uint64), pairs[:, 1].astype(np.int64)

    def _chunk_records(self, offset: int, length: int, compression: str, size: int) -> bytes:
        buf = self._buf
        opcode, record_length = _RECORD.unpack_from(buf, offset)
        if opcode != OP_CHUNK or _RECORD.size + record_length != length:
            raise BagFormatError(f"MCAP chunk index points at byte {offset}, which is not a "
                                 "chunk of the indexed length")
        f = _Fields(buf, offset + _RECORD.size, offset + length)
        f.take(_CHUNK_FIELDS)
        name = f.string()
        compressed = f.u64()
        if f.at + compressed > offset + length or name != compression:
            raise BagFormatError(f"MCAP chunk at byte {offset} disagrees with its index")
        data = memoryview(buf)[f.at:f.at + compressed]
        try:
            decompress = _decompressor(name)
            records = bytes(data) if decompress is None else decompress(data, size)
        finally:
            data.release()
        if len(records) != size:
            raise BagFormatError(f"MCAP chunk at byte {offset} holds {len(records)} bytes, "
                                 f"its index says {size}")
        return records

    def _message_index(self, at: int, channel_id: int) -> list[tuple[int, int]]:
        """(log time, offset in the chunk) of a channel's messages in one chunk."""
        times, offsets = self._message_index_array(at, channel_id)
        return list(zip(times.tolist(), offsets.tolist(), strict=True))


def _message_at(records: bytes, at: int, channel_id: int, log_time: int) -> McapMessage:
    if at + _MESSAGE_HEAD.size > len(records):
        raise BagFormatError(f"MCAP message index points past its chunk (offset {at})")
    opcode, length, cid, _, log = _MESSAGE_HEAD.unpack_from(records, at)
    end = at + _RECORD.size + length
    if opcode != OP_MESSAGE or cid != channel_id or log != log_time or end > len(records):
        raise BagFormatError(f"MCAP message index entry (offset {at}) is not a message of "
                             f"channel {channel_id} at {log_time} ns")
    return McapMessage(cid, log, records[at + _MESSAGE.size:end])


def _scan_chunk(records: bytes, wanted: frozenset[int]) -> list[tuple[int, McapMessage]]:
    """(offset, message) of the wanted channels' messages, read record by record."""
    out = []
    for opcode, start, end in _records(records, 0, len(records)):
        if opcode != OP_MESSAGE:
            continue
        if end - start < MESSAGE_HEADER_BYTES:
            raise BagFormatError("MCAP message record is shorter than its header")
        cid = _U16.unpack_from(records, start)[0]
        if cid in wanted:
            log = _U64.unpack_from(records, start + 6)[0]
            out.append((start - _RECORD.size,
                        McapMessage(cid, log, records[start + MESSAGE_HEADER_BYTES:end])))
    return out


def _chunk_index_record(c: _ChunkIndex, compression: bytes) -> bytes:
    offsets = b"".join(_ID_U64.pack(cid, off) for cid, off in c.message_index_offsets)
    return _record(OP_CHUNK_INDEX, _U64.pack(c.start_ns) + _U64.pack(c.end_ns)
                   + _U64.pack(c.offset) + _U64.pack(c.length) + _U32.pack(len(offsets))
                   + offsets + _U64.pack(c.message_index_length)
                   + _U32.pack(len(compression)) + compression
                   + _U64.pack(c.compressed_size) + _U64.pack(c.uncompressed_size))
