"""Reading bags back for offline analysis, and telling complete bags from interrupted ones.

A bag is *complete* when its metadata.yaml exists and parses, every storage file it lists
exists, each MCAP file ends with a valid footer and summary, and the summary's message
counts agree with metadata.yaml. :class:`~mbc_daq.bag.writer.Rosbag2McapWriter` writes
metadata.yaml last, so a writer that was killed leaves a bag that fails this check.

Complete bags are read by their MCAP summary and message indexes
(:class:`~mbc_daq.bag.mcap_file.McapFileReader`: only the chunks holding the wanted topics
are decompressed and only their messages are cut out); a file without chunk indexes is read
with ``mcap.reader``, and an incomplete one is salvaged with ``mcap``'s stream reader.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from mbc_daq.bag.errors import BagFormatError, IncompleteBagError
from mbc_daq.bag.mcap_file import McapFileReader
from mbc_daq.bag.metadata import MCAP_SUFFIX, METADATA_FILENAME, BagMetadata, read_metadata_file


class BagMessage(NamedTuple):
    """One recorded message: topic, ``pkg/msg/Type``, the CDR bytes, log time (ns)."""

    topic: str
    type_name: str
    cdr_bytes: bytes
    log_time_ns: int


@dataclass(frozen=True)
class Completeness:
    """Result of checking a bag: complete or not, and why not."""

    complete: bool
    reason: str

    def __bool__(self) -> bool:
        return self.complete


def check_bag(bag_dir: str | os.PathLike[str], *,
              metadata: BagMetadata | None = None) -> Completeness:
    """Check a bag directory for completeness (see module doc); never raises for bad bags.

    ``metadata``: the bag's metadata.yaml when the caller has already parsed it."""
    directory = Path(bag_dir)
    meta_path = directory / METADATA_FILENAME
    if not directory.is_dir():
        return Completeness(False, f"{directory} is not a directory")
    if not meta_path.is_file():
        return Completeness(False, f"{meta_path} is missing: the writer did not close the bag")
    if metadata is None:
        try:
            metadata = read_metadata_file(meta_path)
        except (BagFormatError, OSError, UnicodeDecodeError) as err:
            return Completeness(False, f"{meta_path} is unreadable: {err}")
    if metadata.storage_identifier != "mcap":
        return Completeness(False, f"storage_identifier is {metadata.storage_identifier!r}, "
                                   "not 'mcap'")
    if not metadata.relative_file_paths:
        return Completeness(False, "metadata.yaml lists no storage files")
    total = 0
    for rel in metadata.relative_file_paths:
        path = directory / rel
        try:
            count = _finished_mcap_message_count(path)
        except (OSError, McapError, EOFError, ValueError, struct.error) as err:
            return Completeness(False, f"{path}: {err}")
        listed = [f.message_count for f in metadata.files if f.path == rel]
        if listed and listed[0] != count:
            return Completeness(False, f"{path} holds {count} messages, metadata.yaml says "
                                       f"{listed[0]}")
        total += count
    if total != metadata.message_count:
        return Completeness(False, f"files hold {total} messages, metadata.yaml says "
                                   f"{metadata.message_count}")
    return Completeness(True, "complete")


def bag_is_complete(bag_dir: str | os.PathLike[str]) -> bool:
    """True when the bag was closed successfully (metadata.yaml and MCAP footers valid)."""
    return check_bag(bag_dir).complete


def read_bag_metadata(bag_dir: str | os.PathLike[str]) -> BagMetadata:
    """The parsed metadata.yaml of a bag; IncompleteBagError when there is none."""
    path = Path(bag_dir) / METADATA_FILENAME
    if not path.is_file():
        raise IncompleteBagError(
            f"{path} is missing: the bag was not closed (its writer died or aborted); "
            "pass require_complete=False to iter_bag_messages to salvage its messages")
    return read_metadata_file(path)


def iter_bag_messages(
    bag_dir: str | os.PathLike[str],
    *,
    topics: Iterable[str] | None = None,
    log_time_order: bool = True,
    require_complete: bool = True,
    metadata: BagMetadata | None = None,
) -> Iterator[BagMessage]:
    """Iterate a bag's messages as (topic, type_name, cdr_bytes, log_time_ns).

    ``log_time_order`` sorts by log time (ties keep recording order); otherwise messages come
    in recording order. With ``require_complete=False`` an interrupted bag is read as far as
    its data go (recording order, chunks that reached the disk). ``metadata``: the bag's
    parsed metadata.yaml when the caller has it (spares parsing it again).
    """
    directory = Path(bag_dir)
    wanted = None if topics is None else frozenset(topics)
    if require_complete:
        metadata = _complete_metadata(directory, metadata)
        for rel in metadata.relative_file_paths:
            yield from _indexed(directory / rel, wanted, log_time_order=log_time_order)
        return
    for path in sorted(directory.glob(f"*{MCAP_SUFFIX}"), key=_split_index):
        with open(path, "rb") as stream:
            yield from _salvage(stream, wanted)


def _complete_metadata(directory: Path, metadata: BagMetadata | None) -> BagMetadata:
    """The metadata.yaml of a complete bag (parsed once); IncompleteBagError otherwise."""
    if metadata is None and (directory / METADATA_FILENAME).is_file():
        try:
            metadata = read_metadata_file(directory / METADATA_FILENAME)
        except (BagFormatError, OSError, UnicodeDecodeError):
            metadata = None  # check_bag says why
    status = check_bag(directory, metadata=metadata)
    if not status or metadata is None:
        raise IncompleteBagError(f"bag {directory} is incomplete: {status.reason}")
    return metadata


class FixedSizeMessages(NamedTuple):
    """A topic's messages as one array: row i holds the bytes of the i-th message."""

    log_times_ns: npt.NDArray[np.int64]
    payloads: npt.NDArray[np.uint8]


def read_fixed_size_messages(bag_dir: str | os.PathLike[str], *, topic: str,
                             metadata: BagMetadata | None = None) -> FixedSizeMessages | None:
    """A complete bag's messages of one topic as an n × L byte array, in the order of
    :func:`iter_bag_messages`, when they all have the same length L and the MCAP files are
    indexed (:meth:`McapFileReader.fixed_size_payloads`); None otherwise, for the caller to
    iterate them instead. Raises IncompleteBagError like iter_bag_messages."""
    directory = Path(bag_dir)
    metadata = _complete_metadata(directory, metadata)
    times, rows = [], []
    for rel in metadata.relative_file_paths:
        with McapFileReader(directory / rel) as mcap:
            ids = mcap.channel_ids([topic])
            if len(ids) > 1:
                return None
            if not ids:
                continue
            got = mcap.fixed_size_payloads(ids.pop())
            if got is None:
                return None
            times.append(got[0])
            rows.append(got[1])
    rows = [r for r in rows if r.size]
    if len({r.shape[1] for r in rows}) > 1:
        return None
    if not rows:
        return FixedSizeMessages(np.zeros(0, dtype=np.int64), np.zeros((0, 0), dtype=np.uint8))
    return FixedSizeMessages(np.concatenate(times), np.concatenate(rows))


def _indexed(path: Path, wanted: frozenset[str] | None, *, log_time_order: bool
             ) -> Iterator[BagMessage]:
    """A finished MCAP file's messages, by its indexes (mcap.reader if it has none)."""
    with McapFileReader(path) as mcap:
        if mcap.indexed:
            types = {c.id: ("" if (s := mcap.schemas.get(c.schema_id)) is None else s.name)
                     for c in mcap.channels.values()}
            topics = {c.id: c.topic for c in mcap.channels.values()}
            messages = mcap.messages(mcap.channel_ids(wanted), log_time_order=log_time_order)
            for m in messages:
                yield BagMessage(topic=topics[m.channel_id], type_name=types[m.channel_id],
                                 cdr_bytes=m.data, log_time_ns=m.log_time_ns)
            return
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(
                topics=None if wanted is None else sorted(wanted),
                log_time_order=log_time_order):
            yield _bag_message(schema, channel, message)


def _bag_message(schema: Schema | None, channel: Channel, message: Message) -> BagMessage:
    return BagMessage(topic=channel.topic, type_name="" if schema is None else schema.name,
                      cdr_bytes=message.data, log_time_ns=message.log_time)


def _salvage(stream: object, wanted: frozenset[str] | None) -> Iterator[BagMessage]:
    """Linear scan of a possibly truncated MCAP file, stopping at the first damaged record."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    records = StreamReader(stream, skip_magic=False).records  # type: ignore[arg-type]
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except (McapError, EOFError, ValueError, struct.error):
            return
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels[record.channel_id]
            if wanted is None or channel.topic in wanted:
                yield _bag_message(schemas.get(channel.schema_id), channel, record)


def _finished_mcap_message_count(path: Path) -> int:
    """Message count from the summary of a finished MCAP file; raises if it is not finished."""
    with McapFileReader(path) as mcap:
        return mcap.message_count


def _split_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    _, _, idx = stem.rpartition("_")
    return (int(idx) if idx.isdigit() else 0, path.name)
