"""Reading bags back for offline analysis, and telling complete bags from interrupted ones.

A bag is *complete* when its metadata.yaml exists and parses, every storage file it lists
exists, each MCAP file ends with a valid footer and summary, and the summary's message
counts agree with metadata.yaml. :class:`~mbc_daq.bag.writer.Rosbag2McapWriter` writes
metadata.yaml last, so a writer that was killed leaves a bag that fails this check.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from mbc_daq.bag.errors import BagFormatError, IncompleteBagError
from mbc_daq.bag.metadata import METADATA_FILENAME, BagMetadata, read_metadata_file

MCAP_MAGIC = b"\x89MCAP0\r\n"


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


def check_bag(bag_dir: str | os.PathLike[str]) -> Completeness:
    """Check a bag directory for completeness (see module doc); never raises for bad bags."""
    directory = Path(bag_dir)
    meta_path = directory / METADATA_FILENAME
    if not directory.is_dir():
        return Completeness(False, f"{directory} is not a directory")
    if not meta_path.is_file():
        return Completeness(False, f"{meta_path} is missing: the writer did not close the bag")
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
) -> Iterator[BagMessage]:
    """Iterate a bag's messages as (topic, type_name, cdr_bytes, log_time_ns).

    ``log_time_order`` sorts by log time (ties keep recording order); otherwise messages come
    in recording order. With ``require_complete=False`` an interrupted bag is read as far as
    its data go (recording order, chunks that reached the disk).
    """
    directory = Path(bag_dir)
    wanted = None if topics is None else frozenset(topics)
    if require_complete:
        status = check_bag(directory)
        if not status:
            raise IncompleteBagError(f"bag {directory} is incomplete: {status.reason}")
        paths = [directory / p for p in read_bag_metadata(directory).relative_file_paths]
    else:
        paths = sorted(directory.glob("*.mcap"), key=_split_index)
    for path in paths:
        with open(path, "rb") as stream:
            if require_complete:
                reader = make_reader(stream)
                for schema, channel, message in reader.iter_messages(
                        topics=None if wanted is None else sorted(wanted),
                        log_time_order=log_time_order):
                    yield _bag_message(schema, channel, message)
            else:
                yield from _salvage(stream, wanted)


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
    with open(path, "rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagFormatError("not an MCAP file (bad leading magic)")
        stream.seek(0, os.SEEK_END)
        if stream.tell() < 2 * len(MCAP_MAGIC):
            raise BagFormatError("MCAP file is truncated")
        stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagFormatError("MCAP file has no footer magic: writing was interrupted")
        stream.seek(0)
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        raise BagFormatError("MCAP file has no summary statistics")
    return int(summary.statistics.message_count)


def _split_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    _, _, idx = stem.rpartition("_")
    return (int(idx) if idx.isdigit() else 0, path.name)
