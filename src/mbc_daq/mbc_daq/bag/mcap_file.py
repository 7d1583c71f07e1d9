"""McapFileWriter: the MCAP records of a rosbag2 bag, packed at the analyzer's message rate.

The analyzer records ~7 messages per control tick. ``mcap.writer.Writer`` builds each message
as a dataclass and serialises it field by field through a BytesIO (~7 µs a message on the
project's 2-core machine, with Rosbag2McapWriter around it); here a message is one
``struct.pack`` of its 31-byte record header appended with its bytes to the open chunk's
buffer, plus its (log time, offset) in its channel's message index (~1 µs).

The file is byte for byte what ``mcap.writer.Writer`` (mcap-python 1.6) writes when configured
as :class:`mbc_daq.bag.writer.Rosbag2McapWriter` used it: chunked (a chunk is closed as soon as
its uncompressed records exceed ``chunk_size_bytes``; schemas and channels are written into the
open chunk, so they reach the data section with the first message after them), message indexes
after each chunk, no data-section CRC, a metadata record written where the data section stands
when it is added (before the chunk still open), and a summary with the schemas, channels,
statistics, chunk indexes, an empty attachment index group, metadata indexes and summary
offsets, with its CRC in the footer. tests/mbc_daq/test_bag_writer.py compares the two
writers' files for random messages.

Not thread-safe: Rosbag2McapWriter serialises the calls.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import IO, Literal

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

MESSAGE_HEADER_BYTES = 2 + 4 + 8 + 8
"""channel id, sequence, log time, publish time: the Message record's body before its data."""

Compression = Literal["zstd", "lz4", "none"]

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<BQHIQQ")  # record header, channel, sequence, log, publish time
_MESSAGE_INDEX = struct.Struct("<BQHI")  # record header, channel, entries' byte length
_CHUNK = struct.Struct("<BQQQQI")  # record header, start, end, uncompressed size, its CRC
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_ID_U64 = struct.Struct("<HQ")
_STATISTICS = struct.Struct("<BQQHIIIIQQI")
_SUMMARY_OFFSET = struct.Struct("<BQBQQ")
_FOOTER_HEAD = struct.Struct("<BQQQ")


def _string(text: str) -> bytes:
    data = text.encode()
    return _U32.pack(len(data)) + data


def _map(entries: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in entries.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


def _compressor(compression: Compression) -> tuple[bytes, Callable[[bytes], bytes] | None]:
    """(the chunk's compression string, the compressing function) as mcap-python uses them."""
    if compression == "zstd":
        import zstandard

        return b"zstd", zstandard.ZstdCompressor(level=3).compress
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped,unused-ignore]

        compress: Callable[[bytes], bytes] = lz4.frame.compress
        return b"lz4", compress
    if compression == "none":
        return b"", None
    raise ValueError(f"compression = {compression!r} must be one of zstd, lz4, none")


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
    added; ``chunk_size_bytes`` bounds a chunk's uncompressed records as described above."""

    def __init__(self, stream: IO[bytes], *, profile: str, library: str,
                 chunk_size_bytes: int, compression: Compression) -> None:
        self._compression_name, self._compress = _compressor(compression)
        self._stream = stream
        self._chunk_size = chunk_size_bytes
        self._chunk = bytearray()
        self._index: dict[int, list[int]] = {}
        """channel id → [log time, offset in the chunk, …] of the open chunk's messages."""
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        """Messages per channel of the closed chunks, in the order channels first had one."""
        self._chunk_indexes: list[_ChunkIndex] = []
        self._metadata_indexes: list[tuple[int, int, str]] = []
        self._start_ns: int | None = None
        self._end_ns = 0
        header = MAGIC + _record(OP_HEADER, _string(profile) + _string(library))
        stream.write(header)
        self._offset = len(header)

    # -- records -------------------------------------------------------------------------------

    def add_schema(self, *, name: str, encoding: str, data: bytes) -> int:
        """A schema record (into the open chunk); its id."""
        schema_id = len(self._schemas) + 1
        record = _record(OP_SCHEMA, _U16.pack(schema_id) + _string(name) + _string(encoding)
                         + _U32.pack(len(data)) + data)
        self._schemas.append(record)
        self._add_to_chunk(record)
        return schema_id

    def add_channel(self, *, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str]) -> int:
        """A channel record (into the open chunk); its id."""
        channel_id = len(self._channels) + 1
        record = _record(OP_CHANNEL, _U16.pack(channel_id) + _U16.pack(schema_id)
                         + _string(topic) + _string(message_encoding) + _map(metadata))
        self._channels.append(record)
        self._add_to_chunk(record)
        return channel_id

    def add_message(self, channel_id: int, log_time_ns: int, publish_time_ns: int,
                    sequence: int, data: bytes) -> None:
        """One message record appended to the open chunk (the hot path: keep it lean)."""
        chunk = self._chunk
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        entries.append(log_time_ns)
        entries.append(len(chunk))
        chunk += _MESSAGE.pack(OP_MESSAGE, MESSAGE_HEADER_BYTES + len(data), channel_id,
                               sequence, log_time_ns, publish_time_ns)
        chunk += data
        if len(chunk) > self._chunk_size:
            self._close_chunk()

    def add_metadata(self, name: str, entries: Mapping[str, str]) -> None:
        """A metadata record, written at once where the data section stands (the open chunk
        follows it), and indexed in the summary."""
        record = _record(OP_METADATA, _string(name) + _map(entries))
        self._metadata_indexes.append((self._offset, len(record), name))
        self._write(record)

    def finish(self) -> None:
        """Close the open chunk, then data end, summary, footer and the closing magic."""
        self._close_chunk()
        self._write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self._offset
        summary = bytearray()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: list[bytes]) -> None:
            start = len(summary)
            for record in records:
                summary.extend(record)
            groups.append((opcode, summary_start + start, len(summary) - start))

        group(OP_SCHEMA, self._schemas)
        group(OP_CHANNEL, self._channels)
        group(OP_STATISTICS, [self._statistics()])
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

    # -- what has been written -------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        return sum(self._channel_counts.values()) + \
            sum(len(e) for e in self._index.values()) // 2

    def time_range_ns(self) -> tuple[int, int] | None:
        """(earliest, latest) log time of the messages so far; None before the first."""
        start, end = self._start_ns, self._end_ns
        for entries in self._index.values():
            times = entries[::2]
            start = min(times) if start is None else min(start, min(times))
            end = max(end, max(times))
        return None if start is None else (start, end)

    # -- internals -----------------------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)

    def _add_to_chunk(self, record: bytes) -> None:
        self._chunk += record
        if len(self._chunk) > self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        """Write the open chunk and its message indexes; a chunk without messages is dropped
        (with any schema or channel records in it: they are repeated in the summary)."""
        index = self._index
        if not index:
            return
        records = bytes(self._chunk)
        start_ns = min(min(entries[::2]) for entries in index.values())
        end_ns = max(max(entries[::2]) for entries in index.values())
        compressed = records if self._compress is None else self._compress(records)
        name = self._compression_name
        body_tail = _U32.pack(len(name)) + name + _U64.pack(len(compressed))
        head = _CHUNK.pack(OP_CHUNK, 8 + 8 + 8 + 4 + len(body_tail) + len(compressed),
                           start_ns, end_ns, len(records), zlib.crc32(records)) + body_tail
        chunk_offset = self._offset
        self._write(head)
        self._write(compressed)
        message_indexes = bytearray()
        offsets: list[tuple[int, int]] = []
        counts = self._channel_counts
        for channel_id, entries in index.items():
            offsets.append((channel_id, self._offset + len(message_indexes)))
            message_indexes += _MESSAGE_INDEX.pack(OP_MESSAGE_INDEX, 6 + 8 * len(entries),
                                                   channel_id, 8 * len(entries))
            message_indexes += struct.pack(f"<{len(entries)}Q", *entries)
            counts[channel_id] = counts.get(channel_id, 0) + len(entries) // 2
        self._write(bytes(message_indexes))
        self._chunk_indexes.append(_ChunkIndex(
            start_ns=start_ns, end_ns=end_ns, offset=chunk_offset,
            length=len(head) + len(compressed), message_index_offsets=tuple(offsets),
            message_index_length=len(message_indexes), compressed_size=len(compressed),
            uncompressed_size=len(records)))
        self._start_ns = start_ns if self._start_ns is None else min(self._start_ns, start_ns)
        self._end_ns = max(self._end_ns, end_ns)
        self._chunk = bytearray()
        self._index = {}

    def _statistics(self) -> bytes:
        counts = self._channel_counts
        body = _STATISTICS.pack(
            OP_STATISTICS, 8 + 2 + 4 * 4 + 8 + 8 + 4 + 10 * len(counts),
            sum(counts.values()), len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), len(self._chunk_indexes),
            0 if self._start_ns is None else self._start_ns, self._end_ns, 10 * len(counts))
        return body + b"".join(_ID_U64.pack(cid, n) for cid, n in counts.items())


def _chunk_index_record(c: _ChunkIndex, compression: bytes) -> bytes:
    offsets = b"".join(_ID_U64.pack(cid, off) for cid, off in c.message_index_offsets)
    return _record(OP_CHUNK_INDEX, _U64.pack(c.start_ns) + _U64.pack(c.end_ns)
                   + _U64.pack(c.offset) + _U64.pack(c.length) + _U32.pack(len(offsets))
                   + offsets + _U64.pack(c.message_index_length)
                   + _U32.pack(len(compression)) + compression
                   + _U64.pack(c.compressed_size) + _U64.pack(c.uncompressed_size))
