"""Message definitions and type hashes for bag schemas, from installed interface files.

The MCAP ``ros2msg`` schema of a type is its ``.msg`` text followed by every dependency's
text, each after a delimiter line, built exactly as rosbag2's
``LocalMessageDefinitionSource::get_full_text`` (rosbag2_cpp, Jazzy) builds it:

* dependencies of a ``.msg`` are found with the regex
  ``(?:^|\\n)\\s*([a-zA-Z0-9_/]+)(?:\\[[^\\]]*\\])?\\s+`` (primitive names skipped, bare
  names qualified with the current package), kept in a sorted set;
* a depth-first walk appends, for each dependency not seen before,
  ``"\\n" + "=" * 80 + "\\nMSG: " + name + "\\n" + text`` (``name`` as written in the
  ``.msg``, e.g. ``std_msgs/Header``);
* when any ``.msg`` is missing it starts again from the ``.idl`` files (delimiter
  ``IDL: pkg/msg/Type``, the root also preceded by its delimiter; encoding ``ros2idl``).

Files are located through the ament index (``<prefix>/share/ament_index/resource_index/
packages/<pkg>`` marks ``<prefix>/share/<pkg>``) and handled as bytes, so the schema is
byte-for-byte the installed text.

The RIHS01 type hash comes from ``share/<pkg>/msg/<Type>.json`` (written by
rosidl_generator_type_description at build time) and, when that file is absent, is computed
the way rosidl computes it: the type description (the type's fields plus every referenced
type, sorted by name) with default values removed, dumped as JSON with ``", "`` / ``": "``
separators, SHA-256.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mbc_daq.bag.errors import (
    InvalidTypeNameError,
    MessageDefinitionNotFoundError,
    TypeHashError,
)

DELIMITER_RULE = b"=" * 80
"""The rule line rosbag2 puts before each dependency's definition."""

MAX_RECURSION_DEPTH = 50
"""rosbag2's ROS2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH."""

SchemaEncoding = Literal["ros2msg", "ros2idl"]

_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME_RE = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")
# Same patterns as rosbag2 (std::regex ECMAScript on chars: \s is ASCII whitespace, ^ only at
# the start of the text); bytes patterns give exactly those semantics in Python.
_MSG_FIELD_TYPE_RE = re.compile(rb"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_FIELD_TYPE_RE = re.compile(rb'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVE_TYPES = frozenset({
    b"bool", b"byte", b"char", b"float32", b"float64", b"int8", b"uint8",
    b"int16", b"uint16", b"int32", b"uint32", b"int64", b"uint64", b"string",
})
_RIHS01_RE = re.compile(r"^RIHS01_[0-9a-f]{64}$")


@dataclass(frozen=True)
class TypeName:
    """A parsed interface type name: package, interface namespace (msg/srv/action), name."""

    package: str
    namespace: str
    name: str

    @classmethod
    def parse(cls, type_name: str) -> TypeName:
        """Parse ``pkg/msg/Type`` or ``pkg/Type`` (namespace defaults to ``msg``)."""
        match = _TYPE_NAME_RE.match(type_name)
        if match is None:
            raise InvalidTypeNameError(
                f"type_name {type_name!r} is not a ROS 2 interface type name; expected "
                "'pkg/msg/Type' (or 'pkg/Type'), e.g. 'sensor_msgs/msg/Imu'")
        package, namespace, name = match.groups()
        return cls(package=package, namespace=namespace or "msg", name=name)

    @property
    def full(self) -> str:
        """The canonical ``pkg/msg/Type`` form that rosbag2 stores."""
        return f"{self.package}/{self.namespace}/{self.name}"


@dataclass(frozen=True)
class MessageDefinition:
    """A bag schema: type name, MCAP schema encoding, full definition text, type hash."""

    type_name: str
    encoding: SchemaEncoding
    text: bytes
    type_hash: str


def ros_type_name(msg_or_class: object) -> str:
    """The ``pkg/msg/Type`` name of an rclpy message instance or class (e.g. ``Imu``)."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    parts = cls.__module__.split(".")
    if len(parts) < 3 or parts[1] not in ("msg", "srv", "action"):
        raise InvalidTypeNameError(
            f"{cls.__module__}.{cls.__name__} is not a generated rclpy interface class "
            "(expected module 'pkg.msg._type'); pass the type name as 'pkg/msg/Type'")
    return TypeName.parse(f"{parts[0]}/{parts[1]}/{cls.__name__}").full


def resolve_ament_prefixes(
        prefixes: Sequence[str | os.PathLike[str]] | None = None) -> tuple[Path, ...]:
    """The ament prefixes to search: the ones given, else ``AMENT_PREFIX_PATH``.

    When the variable is unset, the running interpreter's prefix is used if it carries an
    ament index (a virtual environment with the ROS 2 wheels installed).
    """
    if prefixes is not None:
        return tuple(Path(p) for p in prefixes)
    raw = os.environ.get("AMENT_PREFIX_PATH", "")
    found = tuple(Path(p) for p in raw.split(os.pathsep) if p)
    if found:
        return found
    if (Path(sys.prefix) / "share" / "ament_index" / "resource_index").is_dir():
        return (Path(sys.prefix),)
    raise MessageDefinitionNotFoundError(
        "AMENT_PREFIX_PATH is not set and this interpreter's prefix has no ament index, so no "
        "interface files can be found; set AMENT_PREFIX_PATH to the install prefix that holds "
        "share/ament_index (the project venv, or a sourced ROS 2 / colcon install), or pass "
        "ament_prefixes=[...]")


class MessageDefinitionSource:
    """Loads and caches full definitions and type hashes through the ament index.

    One instance serves one bag (or many); it only reads files.
    """

    def __init__(self, *, ament_prefixes: Sequence[str | os.PathLike[str]] | None = None) -> None:
        self._prefixes = resolve_ament_prefixes(ament_prefixes)
        self._share_dirs: dict[str, Path] = {}
        self._texts: dict[tuple[str, str], tuple[bytes, tuple[bytes, ...]]] = {}
        self._definitions: dict[str, MessageDefinition] = {}
        self._descriptions: dict[str, dict[str, Any]] = {}

    @property
    def prefixes(self) -> tuple[Path, ...]:
        return self._prefixes

    def share_dir(self, package: str) -> Path:
        """``<prefix>/share/<package>`` of the first prefix whose ament index lists it."""
        if package in self._share_dirs:
            return self._share_dirs[package]
        for prefix in self._prefixes:
            marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
            if marker.is_file():
                share = prefix / "share" / package
                self._share_dirs[package] = share
                return share
        searched = ", ".join(str(p) for p in self._prefixes)
        raise MessageDefinitionNotFoundError(
            f"package {package!r} is not in the ament index of any prefix ({searched}); "
            "install its interface package or extend AMENT_PREFIX_PATH")

    def definition(self, type_name: str) -> MessageDefinition:
        """The schema of ``type_name`` (``pkg/msg/Type``): full text, encoding and hash."""
        parsed = TypeName.parse(type_name)
        key = parsed.full
        if key not in self._definitions:
            encoding, text = self.full_text(key)
            self._definitions[key] = MessageDefinition(
                type_name=key, encoding=encoding, text=text, type_hash=self.type_hash(key))
        return self._definitions[key]

    # -- full text ---------------------------------------------------------------------------

    def full_text(self, root_type_name: str) -> tuple[SchemaEncoding, bytes]:
        """(encoding, text) exactly as rosbag2's get_full_text builds it (see module doc)."""
        seen: set[tuple[str, bytes]] = set()

        def append_recursive(fmt: str, name: bytes, depth: int) -> bytes:
            if depth <= 0:
                raise MessageDefinitionNotFoundError(
                    f"reached max recursion depth {MAX_RECURSION_DEPTH} resolving the "
                    f"definition of {root_type_name}")
            text, dependencies = self._load_spec(fmt, name.decode("ascii"))
            result = text
            for dep in dependencies:
                if (fmt, dep) not in seen:
                    seen.add((fmt, dep))
                    result += b"\n" + _delimiter(fmt, dep)
                    result += append_recursive(fmt, dep, depth - 1)
            return result

        root = root_type_name.encode("ascii")
        try:
            return "ros2msg", append_recursive("msg", root, MAX_RECURSION_DEPTH)
        except _DefinitionFileMissingError:
            pass
        try:
            text = _delimiter("idl", root) + append_recursive("idl", root, MAX_RECURSION_DEPTH)
        except _DefinitionFileMissingError as err:
            raise MessageDefinitionNotFoundError(
                f"no .msg or .idl definition found for {root_type_name} (missing: {err}) in the "
                "share/ directories of the ament prefixes; is its interface package "
                "installed?") from None
        return "ros2idl", text

    def _load_spec(self, fmt: str, type_name: str) -> tuple[bytes, tuple[bytes, ...]]:
        """(text, sorted dependencies) of one interface file (``fmt`` is 'msg' or 'idl')."""
        key = (fmt, type_name)
        if key in self._texts:
            return self._texts[key]
        parsed = TypeName.parse(type_name)
        try:
            share = self.share_dir(parsed.package)
        except MessageDefinitionNotFoundError as err:
            raise _DefinitionFileMissingError(str(err)) from None
        path = share / parsed.namespace / f"{parsed.name}.{fmt}"
        try:
            text = path.read_bytes()
        except OSError:
            raise _DefinitionFileMissingError(str(path)) from None
        deps = _parse_dependencies(fmt, text, parsed.package)
        self._texts[key] = (text, deps)
        return text, deps

    # -- type hashes -------------------------------------------------------------------------

    def type_hash(self, type_name: str) -> str:
        """The RIHS01 hash of ``type_name``: from its installed .json, else computed."""
        parsed = TypeName.parse(type_name)
        stored = self._stored_type_json(parsed)
        if stored is not None:
            for entry in stored.get("type_hashes", []):
                if entry.get("type_name") == parsed.full:
                    value = str(entry.get("hash_string", ""))
                    if _RIHS01_RE.match(value):
                        return value
            raise TypeHashError(
                f"{parsed.full}.json in {self.share_dir(parsed.package)} has no valid RIHS01 "
                "entry for the type itself; the installed interface package looks damaged")
        return calculate_type_hash(self.type_description(parsed.full))

    def type_description(self, type_name: str) -> dict[str, Any]:
        """The full TypeDescription (as rosidl's JSON ``type_description_msg``) of a type."""
        parsed = TypeName.parse(type_name)
        if parsed.full in self._descriptions:
            return self._descriptions[parsed.full]
        stored = self._stored_type_json(parsed)
        if stored is not None and "type_description_msg" in stored:
            description: dict[str, Any] = stored["type_description_msg"]
        else:
            type_map: dict[str, dict[str, Any]] = {}
            self._collect_individual_descriptions(parsed.full, type_map)
            description = _extract_full_type_description(parsed.full, type_map)
        self._descriptions[parsed.full] = description
        return description

    def _stored_type_json(self, parsed: TypeName) -> dict[str, Any] | None:
        path = self.share_dir(parsed.package) / parsed.namespace / f"{parsed.name}.json"
        try:
            raw = path.read_text(encoding="utf-8")
        except OSError:
            return None
        try:
            loaded: dict[str, Any] = json.loads(raw)
        except json.JSONDecodeError as err:
            raise TypeHashError(f"{path} is not valid JSON ({err}); reinstall the package") \
                from None
        return loaded

    def _collect_individual_descriptions(
            self, type_name: str, type_map: dict[str, dict[str, Any]]) -> None:
        """Fill ``type_map`` with the individual description of a type and all it references."""
        if type_name in type_map:
            return
        parsed = TypeName.parse(type_name)
        stored = self._stored_type_json(parsed)
        if stored is not None and "type_description_msg" in stored:
            msg = stored["type_description_msg"]
            for individual in [msg["type_description"], *msg["referenced_type_descriptions"]]:
                type_map.setdefault(individual["type_name"], individual)
            return
        individual = self._individual_description_from_idl(parsed)
        type_map[type_name] = individual
        for fld in individual["fields"]:
            nested = fld["type"]["nested_type_name"]
            if nested:
                self._collect_individual_descriptions(nested, type_map)

    def _individual_description_from_idl(self, parsed: TypeName) -> dict[str, Any]:
        """Serialize one type's fields from its .idl with rosidl's own generator helpers."""
        try:
            from rosidl_generator_type_description import (  # type: ignore[import-untyped,unused-ignore]
                serialize_individual_type_description,
            )
            from rosidl_parser.definition import (  # type: ignore[import-untyped,unused-ignore]
                IdlLocator,
                Message,
            )
            from rosidl_parser.parser import (  # type: ignore[import-untyped,unused-ignore]
                parse_idl_file,
            )
        except ImportError as err:
            raise TypeHashError(
                f"{parsed.full} has no installed .json type description and rosidl_parser / "
                f"rosidl_generator_type_description are not importable ({err}) to compute "
                "its hash; install ros-jazzy-rosidl-generator-type-description") from None
        share = self.share_dir(parsed.package)
        rel = f"{parsed.namespace}/{parsed.name}.idl"
        if not (share / rel).is_file():
            raise TypeHashError(
                f"neither {parsed.name}.json nor {parsed.name}.idl is installed in "
                f"{share / parsed.namespace}; cannot compute the type hash of {parsed.full}")
        idl = parse_idl_file(IdlLocator(str(share), rel))
        for element in idl.content.elements:
            if isinstance(element, Message) and \
                    element.structure.namespaced_type.name == parsed.name:
                result: dict[str, Any] = serialize_individual_type_description(
                    element.structure.namespaced_type, element.structure.members)
                return result
        raise TypeHashError(f"{share / rel} defines no message named {parsed.name}")


class _DefinitionFileMissingError(Exception):
    """Internal: one interface file of the current format is missing (triggers IDL fallback)."""


def _delimiter(fmt: str, type_name: bytes) -> bytes:
    kind = b"MSG: " if fmt == "msg" else b"IDL: "
    return DELIMITER_RULE + b"\n" + kind + type_name + b"\n"


def _parse_dependencies(fmt: str, text: bytes, package: str) -> tuple[bytes, ...]:
    """Dependencies of an interface text, as rosbag2 parses them, in std::set order."""
    deps: set[bytes] = set()
    if fmt == "msg":
        for match in _MSG_FIELD_TYPE_RE.finditer(text):
            name = match.group(1)
            if name in _PRIMITIVE_TYPES:
                continue
            deps.add(name if b"/" in name else package.encode("ascii") + b"/" + name)
    else:
        deps.update(match.group(1) for match in _IDL_FIELD_TYPE_RE.finditer(text))
    return tuple(sorted(deps))  # bytewise order == std::set<std::string> order


def calculate_type_hash(type_description_msg: dict[str, Any]) -> str:
    """RIHS01 hash of a full TypeDescription, exactly as rosidl computes it (REP-2011)."""
    hashable = copy.deepcopy(type_description_msg)
    for individual in [hashable["type_description"], *hashable["referenced_type_descriptions"]]:
        for fld in individual["fields"]:
            fld.pop("default_value", None)
    text = json.dumps(hashable, skipkeys=False, ensure_ascii=True, check_circular=True,
                      allow_nan=False, indent=None, separators=(", ", ": "), sort_keys=False)
    return "RIHS01_" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def _extract_full_type_description(
        type_name: str, type_map: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The type plus all types it references (transitively), sorted by name, as rosidl does."""
    root = type_map[type_name]
    references: set[str] = set()
    queue = [f["type"]["nested_type_name"] for f in root["fields"]
             if f["type"]["nested_type_name"]]
    while queue:
        name = queue.pop()
        if name not in references:
            references.add(name)
            queue.extend(f["type"]["nested_type_name"] for f in type_map[name]["fields"]
                         if f["type"]["nested_type_name"])
    return {
        "type_description": root,
        "referenced_type_descriptions": [type_map[n] for n in sorted(references)],
    }
