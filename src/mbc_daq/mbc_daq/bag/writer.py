"""Rosbag2McapWriter: record serialized (CDR) messages into a rosbag2 bag with MCAP storage.

The bag is what ``ros2 bag record -s mcap`` (Jazzy) leaves behind:

* ``<bag_dir>/<bag_name>_0.mcap``: profile ``ros2``; one ``ros2msg`` schema per type with the
  full definition text (see :mod:`mbc_daq.bag.schema`); one channel per topic with message
  encoding ``cdr`` and metadata ``offered_qos_profiles`` (the v9 QoS list as YAML) and
  ``topic_type_hash`` (RIHS01); chunked, with message indexes, chunk indexes, statistics and
  summary offsets; a ``rosbag2`` metadata record holding the serialized bag metadata.
* ``<bag_dir>/metadata.yaml``: version 9, ``ros_distro: jazzy``.

Crash safety: messages go to the MCAP file as chunks fill; ``close()`` writes the MCAP summary
and footer, waits for every write, fsyncs the file and only then writes metadata.yaml
(temporary file + atomic rename). A bag whose writer died therefore has no metadata.yaml and
is reported incomplete by :func:`mbc_daq.bag.reader.bag_is_complete`.

Threads: with ``background=True`` (the analyzer's ``write_thread`` parameter,
:func:`uses_write_thread`) the closed chunks are compressed, checksummed and written on a
thread of the bag's own, in order, the same bytes (:class:`~mbc_daq.bag.mcap_file.McapFileWriter`);
``close()`` and ``abort()`` end it. A write that failed there (a full disk) raises its own
OSError from the next ``write``/``write_batch``/``close``, as a synchronous write would have
from the call that closed the chunk.

The MCAP records are packed by :class:`mbc_daq.bag.mcap_file.McapFileWriter` (the same bytes
as ``mcap.writer.Writer``, several times faster per message); :meth:`Rosbag2McapWriter.write_batch`
records a batch given as columns (topic indexes, log times, bytes) in one pass.

Chunk compression defaults to zstd: rosbag2's own default is none, but the rig's topics are
dense float arrays sampled at 0.6 to 1 kHz and compress several-fold at a small CPU cost, and
every reader the project relies on (rosbags, mcap + mcap_ros2, Foxglove, ``ros2 bag``) reads
zstd chunks. ``compression="none"`` gives rosbag2's default layout.
"""

from __future__ import annotations

import functools
import operator
import os
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal, Self

import numpy as np
import numpy.typing as npt
from mcap.writer import LIBRARY_IDENTIFIER

from mbc_daq.bag.errors import (
    BagClosedError,
    BagExistsError,
    DuplicateTopicError,
    InvalidTimestampError,
    InvalidTopicError,
    UnknownTopicError,
)
from mbc_daq.bag.mcap_file import Compression, McapFileWriter
from mbc_daq.bag.metadata import (
    MCAP_SUFFIX,
    METADATA_FILENAME,
    SERIALIZATION_FORMAT,
    TIME_MAX_NS,
    BagMetadata,
    FileInfo,
    TopicInfo,
    dump_yaml,
    fsync_directory,
    is_bag_file,
    write_metadata_atomically,
)
from mbc_daq.bag.qos import QosDescription, QosLike, offered_profiles
from mbc_daq.bag.schema import (
    SCHEMA_ENCODING,
    MessageDefinition,
    MessageDefinitionSource,
    TypeName,
)

MCAP_PROFILE = "ros2"
LIBRARY = f"mbc_daq.bag rosbag2-mcap writer; {LIBRARY_IDENTIFIER}"
"""The header's library field; names the mcap-python release whose file layout is reproduced."""
DEFAULT_CHUNK_SIZE_BYTES = 768 * 1024
"""libmcap's default chunk size, which rosbag2's MCAP plugin keeps."""
ROSBAG2_METADATA_RECORD = "rosbag2"
MAX_TIME_NS = (1 << 63) - 1
COMPRESSIONS: tuple[Compression, ...] = ("zstd", "lz4", "none")
WRITE_THREAD_CHOICES = ("auto", "on", "off")
"""The analyzer's ``write_thread`` parameter: see :func:`uses_write_thread`."""


def uses_write_thread(choice: str) -> bool:
    """Whether bags are written with ``background=True`` for a ``write_thread`` choice:
    ``on``, ``off``, or ``auto``: when this process may run on more than one core
    (``os.sched_getaffinity``; on a single core the thread could only take turns with the
    caller, for nothing)."""
    if choice not in WRITE_THREAD_CHOICES:
        raise ValueError(f"write_thread = {choice!r} must be one of "
                         f"{', '.join(WRITE_THREAD_CHOICES)}")
    if choice == "auto":
        return len(os.sched_getaffinity(0)) > 1
    return choice == "on"


@dataclass
class _Topic:
    name: str
    definition: MessageDefinition
    profiles: tuple[QosDescription, ...]
    channel_id: int
    message_count: int = 0


class Rosbag2McapWriter:
    """Writes one rosbag2 bag (one MCAP file) from serialized messages.

    Usage::

        with Rosbag2McapWriter(bag_dir, custom_data={"trial": "m1_rz1"}) as bag:
            bag.add_topic("/glink/imu", "sensor_msgs/msg/Imu", qos=QoSProfile(depth=100))
            bag.write("/glink/imu", cdr_bytes, log_time_ns=t_ns)

    Leaving the ``with`` block normally closes the bag (metadata.yaml written); leaving it with
    an exception aborts it (MCAP finished so its data stays readable, no metadata.yaml).
    Thread-safe: one lock serialises add_topic/write/close. ``background``: closed chunks
    compressed and written on the bag's own thread (module doc, "Threads"); the same file.
    """

    def __init__(
        self,
        bag_dir: str | os.PathLike[str],
        *,
        compression: Compression = "zstd",
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        custom_data: Mapping[str, str] | None = None,
        definitions: MessageDefinitionSource | None = None,
        ament_prefixes: Sequence[str | os.PathLike[str]] | None = None,
        overwrite: bool = False,
        fsync: bool = True,
        background: bool = False,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(
                f"compression = {compression!r} must be one of {', '.join(COMPRESSIONS)}")
        if not isinstance(chunk_size_bytes, int) or not 1024 <= chunk_size_bytes <= 1 << 30:
            raise ValueError(
                f"chunk_size_bytes = {chunk_size_bytes!r} must be an integer in [1024, 2**30]")
        self._custom_data: dict[str, str] = {}
        if custom_data:
            self.update_custom_data(custom_data)
        self._definitions = definitions if definitions is not None else \
            MessageDefinitionSource(ament_prefixes=ament_prefixes)
        self._bag_dir = Path(bag_dir)
        self._bag_name = self._bag_dir.resolve().name
        self._file_name = f"{self._bag_name}_0{MCAP_SUFFIX}"
        self._compression: Compression = compression
        self._fsync = fsync
        _prepare_directory(self._bag_dir, overwrite=overwrite)

        self._lock = threading.Lock()
        # The stream lives until close()/abort(), across calls: no context manager here.
        self._stream: IO[bytes] = open(self._bag_dir / self._file_name, "xb")  # noqa: SIM115
        try:
            self._mcap = McapFileWriter(self._stream, profile=MCAP_PROFILE, library=LIBRARY,
                                        chunk_size_bytes=chunk_size_bytes,
                                        compression=compression, background=background)
        except BaseException:  # e.g. the zstandard/lz4 module is missing: leave no stray file
            self._stream.close()
            (self._bag_dir / self._file_name).unlink(missing_ok=True)
            raise
        self._schema_ids: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._state: Literal["open", "closed", "aborted"] = "open"
        self._sealed = False
        self._metadata: BagMetadata | None = None

    # -- properties --------------------------------------------------------------------------

    @property
    def bag_dir(self) -> Path:
        return self._bag_dir

    @property
    def mcap_path(self) -> Path:
        return self._bag_dir / self._file_name

    @property
    def metadata_path(self) -> Path:
        return self._bag_dir / METADATA_FILENAME

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self._topics.values())

    @property
    def topic_names(self) -> tuple[str, ...]:
        return tuple(self._topics)

    @property
    def is_open(self) -> bool:
        return self._state == "open"

    @property
    def metadata(self) -> BagMetadata:
        """The bag's metadata so far (after close: exactly what metadata.yaml holds)."""
        if self._metadata is not None:
            return self._metadata
        return self._build_metadata()

    # -- API ---------------------------------------------------------------------------------

    def update_custom_data(self, custom_data: Mapping[str, str]) -> None:
        """Add or replace ``custom_data`` entries (string keys and values) before close."""
        for key, value in custom_data.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise TypeError(
                    f"custom_data entries must be str -> str, got {key!r}: {value!r}")
            self._custom_data[key] = value

    def add_topic(self, name: str, type_name: str, *,
                  qos: QosLike | Sequence[QosLike],
                  serialization_format: str = SERIALIZATION_FORMAT) -> None:
        """Declare a topic: its ``pkg/msg/Type`` and the QoS profile(s) its publishers offer.

        Looks the type's definition and hash up now, so a missing interface package fails
        here rather than mid-trial.
        """
        _validate_topic_name(name)
        if serialization_format != SERIALIZATION_FORMAT:
            raise ValueError(f"serialization_format = {serialization_format!r}: only "
                             f"{SERIALIZATION_FORMAT!r} is supported (ROS 2 rmw CDR bytes)")
        profiles = offered_profiles(qos)
        with self._lock:
            self._require_writable()
            definition = self._definitions.definition(TypeName.parse(type_name).full)
            if name in self._topics:
                raise DuplicateTopicError(f"topic {name!r} was already added to this bag")
            schema_id = self._schema_ids.get(definition.type_name)
            if schema_id is None:
                schema_id = self._mcap.add_schema(
                    name=definition.type_name, encoding=SCHEMA_ENCODING,
                    data=definition.text)
                self._schema_ids[definition.type_name] = schema_id
            channel_id = self._mcap.add_channel(
                topic=name,
                message_encoding=serialization_format,
                schema_id=schema_id,
                metadata={
                    "offered_qos_profiles": offered_qos_yaml(profiles),
                    "topic_type_hash": definition.type_hash,
                },
            )
            self._topics[name] = _Topic(name=name, definition=definition, profiles=profiles,
                                        channel_id=channel_id)

    def write(self, topic: str, cdr_bytes: bytes | bytearray | memoryview, log_time_ns: int,
              *, publish_time_ns: int | None = None) -> None:
        """Record one message's serialized bytes, as received, at ``log_time_ns``.

        ``log_time_ns`` is the sample's (simulated) time; the MCAP publish time is the same
        unless given. The MCAP sequence field is the message's 1-based index on its topic.
        """
        log_ns = _timestamp("log_time_ns", log_time_ns)
        pub_ns = log_ns if publish_time_ns is None else \
            _timestamp("publish_time_ns", publish_time_ns)
        data = cdr_bytes if isinstance(cdr_bytes, bytes) else bytes(cdr_bytes)
        with self._lock:
            self._require_writable()
            entry = self._topics.get(topic)
            if entry is None:
                raise self._unknown_topic(topic)
            sequence = entry.message_count + 1
            self._mcap.add_message(entry.channel_id, log_ns, pub_ns, sequence, data)
            entry.message_count = sequence

    def write_batch(self, topics: Sequence[str], topic_index: npt.ArrayLike,
                    log_time_ns: npt.ArrayLike, data: Sequence[bytes],
                    lengths: npt.NDArray[np.int64] | None = None) -> None:
        """Record messages in the order given, message k being ``data[k]`` on
        ``topics[topic_index[k]]`` at ``log_time_ns[k]`` (publish time = log time): the
        recorder's path, as columns packed in one pass; :meth:`write` of each in turn writes
        the same file. Stops at the first invalid message (unknown topic, log time outside
        [0, 2**63 - 1]), those before it recorded.

        ``lengths``: ``len(data[k])`` of each, from a caller that has them anyway (the
        recorder knows its runs' one length), taken as given: the one column not checked
        (a wrong length would misframe the file), so that the messages are not measured
        again; None: measured here."""
        n = len(data)
        index = np.asarray(topic_index, dtype=np.intp)
        # not an array: the values as given (numpy would make 1.5 of a 1 beside it)
        times = log_time_ns if isinstance(log_time_ns, np.ndarray) else \
            np.array(log_time_ns, dtype=object)
        if index.shape != (n,) or times.shape != (n,):
            raise ValueError(f"{n} messages need {n} topic indexes and log times, got "
                             f"{index.shape} and {times.shape}")
        if lengths is not None and lengths.shape != (n,):
            raise ValueError(f"{n} messages need {n} lengths, got {lengths.shape}")
        if n and (int(index.min()) < 0 or int(index.max()) >= len(topics)):
            raise IndexError(f"topic indexes of {len(topics)} topics must be in "
                             f"[0, {len(topics)})")
        with self._lock:
            self._require_writable()
            entries = [self._topics.get(topic) for topic in topics]
            stop, refused = _first_invalid(index, times, topics, entries)
            if stop:
                self._append_batch(entries, index[:stop], times[:stop].astype(np.uint64),
                                   data if stop == n else data[:stop],
                                   None if lengths is None else lengths[:stop])
            if isinstance(refused, str):
                raise self._unknown_topic(refused)
            if refused is not None:
                raise refused

    def _append_batch(self, entries: Sequence[_Topic | None], index: npt.NDArray[np.intp],
                      times: npt.NDArray[np.uint64], data: Sequence[bytes],
                      lengths: npt.NDArray[np.int64] | None) -> None:
        """Valid messages of known topics: their sequences (the 1-based position on their
        topic, counted on from its messages so far) and records."""
        n = len(data)
        counts = np.bincount(index, minlength=len(entries))
        so_far = np.array([0 if e is None else e.message_count for e in entries])
        # the same stable order; 16-bit keys take numpy's radix sort (≈ 3× faster here)
        by_topic = np.argsort(index.astype(np.uint16) if len(entries) <= 1 << 16 else index,
                              kind="stable")
        sequence = np.empty(n, dtype=np.int64)
        sequence[by_topic] = np.arange(1, n + 1) - np.repeat(
            np.cumsum(counts) - counts - so_far, counts)
        channel_ids = np.array([0 if e is None else e.channel_id for e in entries])
        self._mcap.add_messages(channel_ids[index], times, times, sequence, data,
                                lengths=lengths)
        for entry, count in zip(entries, counts.tolist(), strict=True):
            if count and entry is not None:
                entry.message_count += count

    def seal(self) -> None:
        """No more topics or messages (BagClosedError after): the last chunk's compression
        starts now, on the bag's thread when it has one, so that it runs while the caller
        works out what :meth:`close` records (update_custom_data: the analyzer's RMS).
        close() then writes the same file as without it. Idempotent; BagClosedError after
        close or abort."""
        with self._lock:
            self._require_open()
            self._sealed = True
            self._mcap.seal()

    def close(self) -> BagMetadata:
        """Finish the MCAP file, make it durable, then write metadata.yaml atomically.

        Idempotent once closed; raises BagClosedError after abort().
        """
        with self._lock:
            if self._state == "closed":
                assert self._metadata is not None
                return self._metadata
            self._require_open()
            metadata = self._build_metadata()
            try:
                self._mcap.add_metadata(ROSBAG2_METADATA_RECORD,
                                        {"serialized_metadata": metadata.serialized_metadata()})
                self._mcap.finish()
                self._stream.flush()
                if self._fsync:
                    os.fsync(self._stream.fileno())
            except BaseException:
                self._state = "aborted"
                self._mcap.close()
                self._stream.close()
                raise
            self._stream.close()
            if self._fsync:
                fsync_directory(self._bag_dir)
            write_metadata_atomically(self._bag_dir, metadata, fsync=self._fsync)
            self._state = "closed"
            self._metadata = metadata
            return metadata

    def abort(self) -> None:
        """Stop recording without metadata.yaml: the bag stays recognisably incomplete.

        The MCAP file is still finished (summary, footer) when possible, so its messages can
        be inspected with MCAP tools. After a write that failed (the error of an earlier
        call, raised by a later one or not yet), nothing more is written and nothing is
        raised: the file ends where the writes stopped. An error while finishing is raised.
        """
        with self._lock:
            if self._state != "open":
                return
            self._state = "aborted"
            try:
                if self._mcap.settle() is None:
                    self._mcap.finish()
            finally:
                self._mcap.close()
                self._stream.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- internals ---------------------------------------------------------------------------

    def _require_open(self) -> None:
        if self._state != "open":
            raise BagClosedError(
                f"bag {self._bag_dir} is {self._state}; open a new Rosbag2McapWriter")

    def _require_writable(self) -> None:
        self._require_open()
        if self._sealed:
            raise BagClosedError(f"bag {self._bag_dir} is sealed: close() it, or open a new "
                                 "Rosbag2McapWriter")

    def _unknown_topic(self, topic: str) -> UnknownTopicError:
        return UnknownTopicError(f"topic {topic!r} was not added; call add_topic first (known: "
                                 f"{', '.join(self._topics) or 'none'})")

    def _build_metadata(self) -> BagMetadata:
        time_range = self._mcap.time_range_ns()
        if time_range is not None:
            start_ns, duration_ns = time_range[0], time_range[1] - time_range[0]
        else:
            start_ns, duration_ns = TIME_MAX_NS, 0
        message_count = self.message_count
        topics = tuple(
            TopicInfo(name=t.name, type=t.definition.type_name,
                      type_description_hash=t.definition.type_hash,
                      offered_qos_profiles=t.profiles, message_count=t.message_count)
            for t in self._topics.values())
        return BagMetadata(
            duration_ns=duration_ns,
            starting_time_ns=start_ns,
            message_count=message_count,
            topics=topics,
            relative_file_paths=(self._file_name,),
            files=(FileInfo(path=self._file_name, starting_time_ns=start_ns,
                            duration_ns=duration_ns, message_count=message_count),),
            custom_data=dict(self._custom_data),
        )


@functools.lru_cache(maxsize=64)
def offered_qos_yaml(profiles: tuple[QosDescription, ...]) -> str:
    """A channel's ``offered_qos_profiles`` metadata: the YAML text of its profiles. The same
    for every bag of a topic, so emitted once per profile set (PyYAML's pure-Python emitter
    took ≈ 0.6 ms a topic, ≈ 7 ms a bag of the rig's 12 topics)."""
    return dump_yaml([p.to_v9_dict() for p in profiles])


def _first_invalid(index: npt.NDArray[np.intp], times: npt.NDArray[Any],
                   topics: Sequence[str], entries: Sequence[_Topic | None]
                   ) -> tuple[int, str | InvalidTimestampError | None]:
    """Where write_batch must stop and why: (len, None) if nowhere, else the position and
    the unknown topic's name or the log time's error."""
    n = len(index)
    stop: int = n
    error: str | InvalidTimestampError | None = None
    missing = [k for k, entry in enumerate(entries) if entry is None]
    if missing and n:
        hits = np.isin(index, missing)
        if hits.any():
            stop = int(hits.argmax())
            error = topics[index[stop]]
    if times.dtype.kind not in "iu":  # not integers: a Python check of each
        checked = [_checked_timestamp(t) for t in times.tolist()]
        wrong = next((k for k, t in enumerate(checked) if not isinstance(t, int)), n)
    elif n and (int(times.min()) < 0 or int(times.max()) > MAX_TIME_NS):
        wrong = int(((times < 0) | (times > MAX_TIME_NS)).argmax())
    else:
        wrong = n
    if wrong < stop:
        refused = _checked_timestamp(times.tolist()[wrong])
        assert isinstance(refused, InvalidTimestampError)
        stop, error = wrong, refused
    return stop, error


def _checked_timestamp(value: Any) -> int | InvalidTimestampError:
    try:
        return _timestamp("log_time_ns", value)
    except InvalidTimestampError as err:
        return err


def _timestamp(name: str, value: int) -> int:
    try:
        ns = operator.index(value)
    except TypeError:
        raise InvalidTimestampError(
            f"{name} = {value!r} must be an integer number of nanoseconds") from None
    if not 0 <= ns <= MAX_TIME_NS:
        raise InvalidTimestampError(f"{name} = {ns} is outside [0, 2**63 - 1] ns")
    return ns


def _validate_topic_name(name: str) -> None:
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        validate_full_topic_name(name)
    except InvalidTopicNameException as err:
        raise InvalidTopicError(
            f"topic name {name!r} is not a fully qualified ROS 2 topic name "
            f"(e.g. '/glink/imu'): {err}") from None


def _prepare_directory(bag_dir: Path, *, overwrite: bool) -> None:
    """Create the bag directory; refuse a non-empty one unless it holds only a previous bag.

    With ``overwrite=True`` only bag files (``*.mcap``, metadata.yaml and its temporaries) are
    removed; a directory holding anything else is never emptied.
    """
    if bag_dir.exists() and not bag_dir.is_dir():
        raise BagExistsError(f"{bag_dir} exists and is not a directory")
    if bag_dir.is_dir():
        entries = sorted(bag_dir.iterdir())
        if entries and not overwrite:
            raise BagExistsError(
                f"bag directory {bag_dir} is not empty; choose a new directory or pass "
                "overwrite=True to replace the bag in it")
        foreign = [e.name for e in entries if not is_bag_file(e)]
        if foreign:
            raise BagExistsError(
                f"bag directory {bag_dir} holds non-bag entries ({', '.join(foreign)}); "
                "refusing to overwrite it")
        for entry in entries:
            entry.unlink()
    bag_dir.mkdir(parents=True, exist_ok=True)
