"""rosbag2 ``metadata.yaml`` (version 9, as Jazzy writes it): model, emitter, parser.

Field names, order and encodings follow ``rosbag2_storage/yaml.hpp`` and ``qos.cpp``:
durations as ``{nanoseconds}``, times as ``{nanoseconds_since_epoch}``, per-topic
``offered_qos_profiles`` as a list of QoS mappings (v9), ``custom_data: ~`` when empty.
The emitter is PyYAML's safe dumper in yaml-cpp's block layout (2-space indent, sequences
indented under their key, ``[]`` for an empty sequence on its own line, ``~`` for None), so
the file reads like one rosbag2 wrote and any YAML parser reads it back to the same values.
That emitter is pure Python (≈ 13 ms for a sweep bag's 12 kB, twice: the MCAP metadata
record and metadata.yaml), so a bag's metadata is emitted once (metadata.yaml is the record's
text under its key) and by shape (:func:`dump_yaml_by_shape`: the layout of the bags' common
shape once, each scalar's text once per value, a string led by an indicator — the trial
descriptor's JSON — written double-quoted without the emitter): ≈ 0.3 ms a bag, the same text.
"""

from __future__ import annotations

import functools
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml  # type: ignore[import-untyped,unused-ignore]

from mbc_daq.bag.errors import BagFormatError
from mbc_daq.bag.qos import QosDescription, qos_description

METADATA_FILENAME = "metadata.yaml"
METADATA_KEY = "rosbag2_bagfile_information"
"""metadata.yaml's one top-level key, above the mapping the MCAP metadata record holds."""
_INDENT = " " * 2
"""The emitter's indent step (dump_yaml)."""
MCAP_SUFFIX = ".mcap"
"""A bag's storage files (rosbag2's mcap plugin: ``<bag name>_<n>.mcap``)."""
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
STORAGE_IDENTIFIER = "mcap"
SERIALIZATION_FORMAT = "cdr"
TIME_MAX_NS = (1 << 63) - 1
"""rosbag2's starting_time of a bag without messages (time_point::max())."""
_SAFE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it (the same values; 4.6 ms instead of 43 ms for a
sweep bag's 10 kB metadata.yaml on the 2-core development machine), else the pure-Python one."""


@dataclass(frozen=True)
class TopicInfo:
    """One entry of ``topics_with_message_count``."""

    name: str
    type: str
    type_description_hash: str
    offered_qos_profiles: tuple[QosDescription, ...]
    message_count: int
    serialization_format: str = SERIALIZATION_FORMAT

    def to_dict(self) -> dict[str, Any]:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": self.serialization_format,
                "offered_qos_profiles": [q.to_v9_dict() for q in self.offered_qos_profiles],
                "type_description_hash": self.type_description_hash,
            },
            "message_count": self.message_count,
        }


@dataclass(frozen=True)
class FileInfo:
    """One entry of ``files``: a storage file and its own time span and count."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "duration": {"nanoseconds": self.duration_ns},
            "message_count": self.message_count,
        }


@dataclass(frozen=True)
class BagMetadata:
    """Everything ``metadata.yaml`` holds (``rosbag2_bagfile_information``)."""

    duration_ns: int
    starting_time_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    relative_file_paths: tuple[str, ...]
    files: tuple[FileInfo, ...]
    custom_data: Mapping[str, str] = field(default_factory=dict)
    version: int = METADATA_VERSION
    storage_identifier: str = STORAGE_IDENTIFIER
    compression_format: str = ""
    compression_mode: str = ""
    ros_distro: str = ROS_DISTRO

    def to_dict(self) -> dict[str, Any]:
        """The inner mapping, keys in rosbag2's order."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [t.to_dict() for t in self.topics],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [f.to_dict() for f in self.files],
            "custom_data": dict(self.custom_data) if self.custom_data else None,
            "ros_distro": self.ros_distro,
        }

    def to_yaml(self) -> str:
        """The text of metadata.yaml: :meth:`serialized_metadata` under its key, two spaces
        deeper (what emitting the whole document gives, since no scalar ever spans lines,
        and half the emitter's work of a bag)."""
        inner = self.serialized_metadata().replace("\n", "\n" + _INDENT)
        return f"{METADATA_KEY}:\n{_INDENT}{inner}\n"

    @functools.cached_property
    def _serialized(self) -> str:
        return dump_yaml_by_shape(self.to_dict())

    def serialized_metadata(self) -> str:
        """The inner mapping as YAML: the MCAP ``rosbag2`` metadata record's value."""
        return self._serialized

    @property
    def end_time_ns(self) -> int:
        """Log time of the last message (starting time + duration)."""
        return self.starting_time_ns + self.duration_ns

    def topic(self, name: str) -> TopicInfo:
        """The entry of one topic, by name."""
        for info in self.topics:
            if info.name == name:
                return info
        raise KeyError(f"topic {name!r} is not in this bag; topics: "
                       f"{', '.join(t.name for t in self.topics)}")

    @classmethod
    def from_yaml(cls, text: str) -> BagMetadata:
        """Parse metadata.yaml text (version 9, or older with QoS as a YAML string)."""
        try:
            doc = yaml.load(text, Loader=_SAFE_LOADER)
        except yaml.YAMLError as err:
            raise BagFormatError(f"metadata.yaml is not valid YAML: {err}") from None
        try:
            info = doc[METADATA_KEY]
            return cls(
                version=int(info["version"]),
                storage_identifier=str(info["storage_identifier"]),
                duration_ns=int(info["duration"]["nanoseconds"]),
                starting_time_ns=int(info["starting_time"]["nanoseconds_since_epoch"]),
                message_count=int(info["message_count"]),
                topics=tuple(_topic_from_dict(t) for t in info["topics_with_message_count"]),
                compression_format=str(info.get("compression_format", "") or ""),
                compression_mode=str(info.get("compression_mode", "") or ""),
                relative_file_paths=tuple(str(p) for p in info["relative_file_paths"]),
                files=tuple(_file_from_dict(f) for f in info.get("files", []) or []),
                custom_data={str(k): str(v) for k, v in (info.get("custom_data") or {}).items()},
                ros_distro=str(info.get("ros_distro", "") or ""),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise BagFormatError(
                f"metadata.yaml lacks or mistypes a rosbag2_bagfile_information field: "
                f"{err!r}") from None


def read_metadata_file(path: str | os.PathLike[str]) -> BagMetadata:
    """Parse a metadata.yaml file."""
    return BagMetadata.from_yaml(Path(path).read_text(encoding="utf-8"))


def is_bag_file(entry: Path) -> bool:
    """Whether ``entry`` is one of the files a bag consists of: metadata.yaml, an MCAP storage
    file, or the temporary file :func:`write_metadata_atomically` renames to metadata.yaml.

    The one "is this a bag file?" predicate (overwriting a bag, removing a stale one before a
    trial is redone). A symlink never is, whatever it points to, so clearing a bag's files
    never touches a link a user put there.
    """
    name = entry.name
    return entry.is_file() and not entry.is_symlink() and (
        name == METADATA_FILENAME or name.endswith(MCAP_SUFFIX)
        or (name.startswith(f".{METADATA_FILENAME}.") and name.endswith(".tmp")))


def is_bag_dir(path: Path) -> bool:
    """A directory that holds a bag (metadata.yaml or an MCAP file), complete or not."""
    return path.is_dir() and ((path / METADATA_FILENAME).is_file()
                              or any(p.is_file() for p in path.glob(f"*{MCAP_SUFFIX}")))


def write_metadata_atomically(bag_dir: str | os.PathLike[str], metadata: BagMetadata,
                              *, fsync: bool = True) -> Path:
    """Write ``<bag_dir>/metadata.yaml`` via a temporary file and an atomic rename.

    Readers therefore see either no metadata.yaml or a complete one, never a partial file.
    """
    directory = Path(bag_dir)
    final = directory / METADATA_FILENAME
    tmp = directory / f".{METADATA_FILENAME}.{os.getpid()}.tmp"
    data = metadata.to_yaml().encode("utf-8")
    with open(tmp, "wb") as out:
        out.write(data)
        out.flush()
        if fsync:
            os.fsync(out.fileno())
    os.replace(tmp, final)
    if fsync:
        fsync_directory(directory)
    return final


def fsync_directory(directory: str | os.PathLike[str]) -> None:
    """Make a rename or file creation inside ``directory`` durable (POSIX; no-op elsewhere)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# -- YAML emitter (PyYAML, in yaml-cpp's block layout) ---------------------------------------

class _YamlCppLayoutDumper(yaml.SafeDumper):  # type: ignore[misc,unused-ignore]
    """PyYAML's safe dumper in the layout of yaml-cpp (rosbag2's emitter).

    Plain ``yaml.safe_dump`` reads back to the same values but is not the text rosbag2 writes
    (``- `` at its key's indent, ``e: []``, ``''``, ``null``), so bags would differ from the
    rig's and from ``ros2 bag record``'s. PyYAML still decides what needs quoting and how to
    escape it; only the layout is yaml-cpp's: sequences indented under their key, an empty
    ``[]``/``{}`` value on a line of its own, double quotes where PyYAML would pick single
    ones, and ``~`` for None.
    """

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)

    def choose_scalar_style(self) -> str:
        style: str = super().choose_scalar_style()
        return '"' if style == "'" else style

    def _empty_value_on_its_own_line(self) -> None:
        if not self.flow_level and self.mapping_context and not self.simple_key_context:
            key_indent = self.indent
            self.indent = (key_indent or 0) + 2
            self.write_indent()
            self.indent = key_indent

    def expect_flow_sequence(self) -> None:
        self._empty_value_on_its_own_line()
        super().expect_flow_sequence()

    def expect_flow_mapping(self) -> None:
        self._empty_value_on_its_own_line()
        super().expect_flow_mapping()


_YamlCppLayoutDumper.add_representer(
    type(None), lambda dumper, _value: dumper.represent_scalar("tag:yaml.org,2002:null", "~"))


def dump_yaml(node: Any) -> str:
    """Block-style YAML text of a tree of dicts, lists and scalars (no trailing newline).

    Keys keep their order; the text is ASCII (anything else is escaped) and never wrapped.
    """
    text: str = yaml.dump(node, Dumper=_YamlCppLayoutDumper, default_flow_style=False,
                          sort_keys=False, allow_unicode=False, width=math.inf,
                          indent=len(_INDENT))
    return text.removesuffix("\n").removesuffix("\n...")  # '...': the end of a bare scalar


def dump_yaml_by_shape(node: Any) -> str:
    """:func:`dump_yaml` of a tree whose layout repeats (every bag's metadata has the same
    keys and list lengths, only the scalars change): the emitter's text for the tree's shape,
    with tokens for the scalars, is kept once per shape, and each scalar's own text once per
    value, then joined. The same text, because with an unbounded width no scalar spans
    lines or changes another line (tests/mbc_daq/test_bag_metadata.py checks on any tree);
    a tree this does not cover (keys that are not strings, scalars that are not str, int,
    bool or None, a key holding the token text) is emitted whole."""
    leaves: list[Any] = []
    shape = _shape(node, leaves)
    pieces = _layout(shape) if isinstance(shape, tuple) else None  # a bare scalar: whole
    if pieces is None:
        return dump_yaml(node)
    out = [pieces[0]]
    for leaf, piece in zip(leaves, pieces[1:], strict=True):
        text = _scalar_text(type(leaf).__name__, leaf)
        if text is None:
            return dump_yaml(node)
        out += (text, piece)
    return "".join(out)


_LEAF_TYPES = (str, int, bool, type(None))
_TOKEN = "mbcscalar{:07d}"
_TOKENS = re.compile(r"mbcscalar(\d{7})")
"""A scalar's place in a shape's text: emitted plain, as it is."""
Shape = tuple[Any, ...] | None
"""("map", ((key, shape), …)), ("seq", (shape, …)) or None for a scalar."""


def _shape(node: Any, leaves: list[Any]) -> Shape | bool:
    """The node's shape, its scalars appended to leaves in the emitter's order; False if it
    is not a tree of string-keyed dicts, lists and _LEAF_TYPES."""
    if type(node) in _LEAF_TYPES:
        leaves.append(node)
        return None
    if type(node) is dict:
        items = []
        for key, value in node.items():
            inner = _shape(value, leaves)
            if type(key) is not str or inner is False:
                return False
            items.append((key, inner))
        return ("map", tuple(items))
    if type(node) is list:
        inner_shapes = [_shape(value, leaves) for value in node]
        return False if False in inner_shapes else ("seq", tuple(inner_shapes))
    return False


@functools.lru_cache(maxsize=16)
def _layout(shape: Shape) -> list[str] | None:
    """The text of the shape between its scalars (one more piece than scalars), or None when
    a key holds the token text."""
    count = iter(range(1 << 30))

    def tree(s: Shape) -> Any:
        if s is None:
            return _TOKEN.format(next(count))
        kind, items = s
        if kind == "map":
            return {key: tree(value) for key, value in items}
        return [tree(value) for value in items]

    parts = _TOKENS.split(dump_yaml(tree(shape)))
    if parts[1::2] != [f"{k:07d}" for k in range(next(count))]:
        return None
    return parts[0::2]


def _scalar_text(kind: str, value: Any) -> str | None:
    """A scalar's text as a mapping's value (its type's name keeps True apart from 1); None
    if it were not one line. An integer and a string that starts with an indicator are written
    here, without the emitter (a bag's counts and times, and its descriptor JSON: ≈ 4 kB, new
    every trial, ≈ 3 ms through PyYAML's character-by-character analysis and writer)."""
    if kind == "int":  # SafeRepresenter.represent_int: str(value), plain (it resolves as int)
        return str(value)
    if kind == "str" and value[:1] in _LEADING_INDICATORS:
        return _double_quoted(value)
    return _emitted_scalar_text(kind, value)


@functools.lru_cache(maxsize=512)
def _emitted_scalar_text(kind: str, value: Any) -> str | None:
    text = dump_yaml({"k": value})
    return text[3:] if text.startswith("k: ") and "\n" not in text else None


_LEADING_INDICATORS = frozenset("#,[]{}&*!|>'\"%@`")
"""First characters that make PyYAML's analysis (Emitter.analyze_scalar) refuse a plain
scalar, whatever follows: such a string is quoted, single quotes being double ones in the
yaml-cpp layout (_YamlCppLayoutDumper.choose_scalar_style), so always double-quoted."""
_UNPRINTABLE = re.compile(r"[^\x20-\x7e]")
"""What Emitter.write_double_quoted escapes besides '"' and '\\' (allow_unicode=False):
everything outside printable ASCII."""
_ESCAPES: dict[str, str] = yaml.emitter.Emitter.ESCAPE_REPLACEMENTS


def _escape(match: re.Match[str]) -> str:
    ch = match.group()
    short = _ESCAPES.get(ch)
    if short is not None:
        return "\\" + short
    code = ord(ch)
    return f"\\x{code:02X}" if code <= 0xFF else \
        f"\\u{code:04X}" if code <= 0xFFFF else f"\\U{code:08X}"


def _double_quoted(text: str) -> str:
    """What Emitter.write_double_quoted writes for ``text`` with the unbounded width of
    dump_yaml (never a line break): '"' and '\\' escaped by a backslash, every other
    character outside printable ASCII by its escape, in C but for those few."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    if _UNPRINTABLE.search(escaped):
        escaped = _UNPRINTABLE.sub(_escape, escaped)
    return f'"{escaped}"'


# -- parsing helpers ------------------------------------------------------------------------

def _topic_from_dict(entry: Mapping[str, Any]) -> TopicInfo:
    meta = entry["topic_metadata"]
    profiles_raw = meta.get("offered_qos_profiles", []) or []
    if isinstance(profiles_raw, str):  # version <= 8: a YAML string with integer policies
        profiles_raw = yaml.safe_load(profiles_raw) or []
    profiles: Sequence[Mapping[str, Any]] = profiles_raw
    return TopicInfo(
        name=str(meta["name"]),
        type=str(meta["type"]),
        serialization_format=str(meta["serialization_format"]),
        offered_qos_profiles=tuple(qos_description(p) for p in profiles),
        type_description_hash=str(meta.get("type_description_hash", "") or ""),
        message_count=int(entry["message_count"]),
    )


def _file_from_dict(entry: Mapping[str, Any]) -> FileInfo:
    return FileInfo(
        path=str(entry["path"]),
        starting_time_ns=int(entry["starting_time"]["nanoseconds_since_epoch"]),
        duration_ns=int(entry["duration"]["nanoseconds"]),
        message_count=int(entry["message_count"]),
    )
