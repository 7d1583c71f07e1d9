"""Say whether two sweep directories hold the same results, bit for bit.

    python -m tools.compare_sweeps BEFORE_DIR AFTER_DIR

A refactoring that promises "results and bags unchanged" is checked with this: run the same
sweep before and after the change (e.g. ``make sweep SWEEP_ARGS="-p output_dir:=/tmp/before"``
on the old commit and ``.../tmp/after`` on the new one) and compare.

What must be equal:

* every file of every trial's bag directory (``<dir>/<trial_id>/*``: the MCAP files and
  metadata.yaml), byte for byte (SHA-256), and the same set of trial directories. A bag
  names the run it belongs to: the trial descriptor (recorded on ``/mbc/trial`` and in
  metadata.yaml) carries the ``sweep_id`` (from the clock) and the ``bag_dir``. So two runs
  are byte-identical only with the same sweep id and directory; otherwise a file whose bytes
  differ is compared again with the after run's sweep id and directory written back to the
  before run's: metadata.yaml as text, an MCAP file record by record (schemas, channels,
  every message's topic, times, sequence and data, metadata records, attachments: what a
  reader sees; chunking and compression are then not compared). Files equal that way count
  as "identical up to the run's identity". The directory can be substituted only when both
  paths are equally long (a CDR string carries its length): give the runs directories of
  equal length (``/tmp/sweep-before``, ``/tmp/sweep-after1``), or the same path one after
  the other;
* every field of summary.json, except the ones that describe the run rather than its results:
  ``sweep_id``, each record's absolute ``bag`` path (its last component, the trial id, must
  still match) and the run figures under ``extra`` listed in :data:`RUN_DEPENDENT_EXTRA`.

A bag file that is not identical even up to the run's identity is compared once more, field
by field, to say exactly what differs: the trial descriptor (the ``/mbc/trial`` message,
decoded with the bag's own schema, and the ``mbc_trial`` JSON of metadata.yaml and of the
MCAP's rosbag2 metadata record) key by key, every other message and record byte for byte.
A change that adds descriptor fields (issue 11: ``descriptor_version`` 2 with
``arm_definition`` and ``task_definition``) is checked with ``--allow-descriptor KEY``
(repeatable): a file whose only differences are those keys counts as "identical but for the
allowed descriptor keys", each key's difference listed with the number of files, while a
single other changed byte is still a difference. ``--allow-summary PATH`` (repeatable) does the
same for summary.json fields at or below PATH (e.g. ``extra.request.arm_definitions``); the
records (``trials``) can be allowed only by naming them.

Exit 0 when equal (but for what was allowed), 1 when anything else differs (each difference
listed, at most :data:`MAX_LISTED` per kind), 2 for an unusable argument.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

SUMMARY_NAME = "summary.json"
# summary.json "extra" fields that depend on the run (wall clock, worker count, executor),
# not on the results: a jobs:=2 run must compare equal to a jobs:=1 run.
RUN_DEPENDENT_EXTRA = frozenset({"wall_time_s", "us_per_tick", "jobs", "executor"})
MAX_LISTED = 20
DESCRIPTOR_TOPIC = "/mbc/trial"
DESCRIPTOR_METADATA_KEY = "mbc_trial"
"""The trial descriptor in a bag: the /mbc/trial message (diagnostic_msgs/DiagnosticStatus,
one KeyValue per field) and metadata.yaml custom_data[mbc_trial] (the same fields as JSON)."""
FIELD_FILES = frozenset({".mcap", ".yaml"})
"""Bag files compared field by field when their bytes differ (the MCAP files, metadata.yaml)."""
RUN_IDENTITY_KEYS = frozenset({"sweep_id", "bag_dir"})
"""Descriptor keys that name the run, not the trial: never a difference between two runs."""


class CompareError(ValueError):
    """An argument is not a sweep directory."""


def file_digests(trial_dir: Path) -> dict[str, str]:
    """SHA-256 of every regular file directly in ``trial_dir``, by file name."""
    return {path.name: hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(trial_dir.iterdir()) if path.is_file()}


def bag_digests(sweep_dir: Path) -> dict[str, dict[str, str]]:
    """File digests of every trial directory (a directory holding a metadata.yaml)."""
    return {child.name: file_digests(child) for child in sorted(sweep_dir.iterdir())
            if child.is_dir() and (child / "metadata.yaml").is_file()}


def comparable_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """summary.json without the fields that describe the run rather than its results."""
    kept = {key: value for key, value in summary.items() if key != "sweep_id"}
    extra = kept.get("extra")
    if isinstance(extra, Mapping):
        kept["extra"] = {key: value for key, value in extra.items()
                         if key not in RUN_DEPENDENT_EXTRA}
    trials = kept.get("trials")
    if isinstance(trials, list):
        kept["trials"] = [_without_bag_location(record) for record in trials]
    return kept


def _without_bag_location(record: Any) -> Any:
    if not isinstance(record, Mapping) or not isinstance(record.get("bag"), str):
        return record
    return {**record, "bag": Path(record["bag"]).name}


def json_differences(before: Any, after: Any, *, where: str = "") -> list[str]:
    """Every leaf at which two JSON values differ, as ``path: before != after``."""
    if isinstance(before, Mapping) and isinstance(after, Mapping):
        found: list[str] = []
        for key in sorted(set(before) | set(after), key=str):
            at = f"{where}.{key}" if where else str(key)
            if key not in after:
                found.append(f"{at}: only in before")
            elif key not in before:
                found.append(f"{at}: only in after")
            else:
                found.extend(json_differences(before[key], after[key], where=at))
        return found
    if isinstance(before, list) and isinstance(after, list):
        if len(before) != len(after):
            return [f"{where}: {len(before)} items != {len(after)} items"]
        found = []
        for index, (b, a) in enumerate(zip(before, after, strict=True)):
            label = b.get("trial_id", index) if isinstance(b, Mapping) else index
            found.extend(json_differences(b, a, where=f"{where}[{label}]"))
        return found
    # Types matter: 1 and 1.0 are written differently in summary.json.
    if type(before) is not type(after) or before != after:
        return [f"{where}: {before!r} != {after!r}"]
    return []


@dataclass(frozen=True)
class RunIdentity:
    """The strings by which a bag names its run: the sweep id and the sweep directory."""

    sweep_id: str
    directory: str

    def rewrites_to(self, other: RunIdentity) -> list[tuple[bytes, bytes]]:
        """Byte substitutions that turn this run's identity into ``other``'s, where they keep
        every length (so a CDR string stays well-formed)."""
        pairs = [(self.sweep_id.encode(), other.sweep_id.encode()),
                 (self.directory.encode(), other.directory.encode())]
        return [(a, b) for a, b in pairs if a != b and len(a) == len(b) and a]


def _rewrite(data: bytes, rewrites: Sequence[tuple[bytes, bytes]]) -> bytes:
    for old, new in rewrites:
        data = data.replace(old, new)
    return data


def mcap_records(path: Path, rewrites: Sequence[tuple[bytes, bytes]], *,
                 messages: bool = True) -> Iterator[tuple[Any, ...]]:
    """What a reader sees in an MCAP file, with ``rewrites`` applied to every payload
    (``messages`` False: all but the messages)."""
    with path.open("rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        yield ("header", header.profile, header.library)
        for schema, channel, message in (reader.iter_messages(log_time_order=False)
                                         if messages else ()):
            yield ("message", schema.name if schema else None, schema.encoding if schema
                   else None, schema.data if schema else None, channel.topic,
                   channel.message_encoding, sorted(channel.metadata.items()), message.log_time,
                   message.publish_time, message.sequence, _rewrite(message.data, rewrites))
    with path.open("rb") as stream:
        for record in make_reader(stream).iter_metadata():
            yield ("metadata", record.name,
                   sorted((k, _rewrite(v.encode(), rewrites)) for k, v in
                          record.metadata.items()))
    with path.open("rb") as stream:
        for attachment in make_reader(stream).iter_attachments():
            yield ("attachment", attachment.name, attachment.media_type, attachment.log_time,
                   attachment.create_time, _rewrite(attachment.data, rewrites))


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text)} chars)"


def descriptor_key_differences(before: Mapping[str, Any], after: Mapping[str, Any]
                               ) -> dict[str, str]:
    """Key → how it differs, between two descriptors (the run identity keys left out)."""
    found: dict[str, str] = {}
    for key in sorted(set(before) | set(after)):
        if key in RUN_IDENTITY_KEYS:
            continue
        if key not in after:
            found[key] = "only in before"
        elif key not in before:
            found[key] = "only in after"
        elif before[key] != after[key]:
            found[key] = f"{_short(before[key])} != {_short(after[key])}"
    return found


@dataclass(frozen=True)
class FieldComparison:
    """A bag file compared field by field: the descriptor keys that differ (key → how) and
    whether anything else differs (a message, a record, a metadata field)."""

    descriptor: Mapping[str, str]
    other: list[str]


def _descriptor_message(schema: Any, data: bytes) -> tuple[tuple[Any, ...], dict[str, str]
                                                               ] | None:
    """(level, name, message) and the key/values of a DiagnosticStatus; None if it does not
    decode with its schema (the values, not the run-naming hardware_id)."""
    try:
        msg = DecoderFactory().decoder_for("cdr", schema)(data)  # type: ignore[misc]
        return ((msg.level, msg.name, msg.message),
                {kv.key: kv.value for kv in msg.values})
    except Exception:  # any payload that does not decode is compared as bytes
        return None


def _metadata_fields(text: str) -> tuple[Any, dict[str, Any]]:
    """metadata.yaml (or the MCAP's serialized_metadata) without its descriptor, and the
    descriptor as a dict ({} when there is none)."""
    data: Any = yaml.safe_load(text)
    wrapped = isinstance(data, dict) and "rosbag2_bagfile_information" in data
    info: Any = data["rosbag2_bagfile_information"] if wrapped else data  # the MCAP's: bare
    custom: Any = info.get("custom_data") if isinstance(info, dict) else None
    if not isinstance(custom, dict) or DESCRIPTOR_METADATA_KEY not in custom:
        return data, {}
    custom = dict(custom)
    descriptor = json.loads(custom.pop(DESCRIPTOR_METADATA_KEY))
    info = {**info, "custom_data": custom}
    return ({**data, "rosbag2_bagfile_information": info} if wrapped else info), descriptor


def _compare_metadata_text(before: str, after: str, where: str,
                           descriptor: dict[str, str], other: list[str]) -> None:
    try:
        rest_b, desc_b = _metadata_fields(before)
        rest_a, desc_a = _metadata_fields(after)
    except (yaml.YAMLError, ValueError, AttributeError):
        if before != after:
            other.append(f"{where} differs")
        return
    descriptor.update(descriptor_key_differences(desc_b, desc_a))
    other.extend(_short(f"{where}: {d}", 300) for d in json_differences(rest_b, rest_a))


def _mcap_messages(path: Path) -> Iterator[tuple[Any, Any, Any]]:
    with path.open("rb") as stream:
        yield from make_reader(stream).iter_messages(log_time_order=False)


def _head(schema: Any, channel: Any, message: Any) -> tuple[Any, ...]:
    """Everything of a message record but its data."""
    return (schema.name if schema else None, schema.encoding if schema else None,
            schema.data if schema else None, channel.topic, channel.message_encoding,
            sorted(channel.metadata.items()), message.log_time, message.publish_time,
            message.sequence)


def compare_fields(before: Path, after: Path, *, rewrites: Sequence[tuple[bytes, bytes]] = ()
                   ) -> FieldComparison:
    """Compare two bag files field by field (see the module docstring)."""
    descriptor: dict[str, str] = {}
    other: list[str] = []
    if before.suffix != ".mcap":
        _compare_metadata_text(before.read_text(encoding="utf-8"), _rewrite(
            after.read_bytes(), rewrites).decode("utf-8"), before.name, descriptor, other)
        return FieldComparison(descriptor, other)
    for index, (b, a) in enumerate(itertools.zip_longest(_mcap_messages(before),
                                                          _mcap_messages(after))):
        if b is None or a is None:
            other.append(f"message {index}: only in {'after' if b is None else 'before'}")
            continue
        (schema_b, channel_b, msg_b), (schema_a, channel_a, msg_a) = b, a
        head_b, head_a = _head(schema_b, channel_b, msg_b), _head(schema_a, channel_a, msg_a)
        data_a = _rewrite(msg_a.data, rewrites)
        if head_b == head_a and msg_b.data == data_a:
            continue
        if head_b == head_a and channel_b.topic == DESCRIPTOR_TOPIC and schema_b is not None:
            decoded_b = _descriptor_message(schema_b, msg_b.data)
            decoded_a = _descriptor_message(schema_a, msg_a.data)
            if decoded_b is not None and decoded_a is not None:
                if decoded_b[0] != decoded_a[0]:
                    other.append(f"message {index} ({DESCRIPTOR_TOPIC}): level, name or "
                                 "message differs")
                descriptor.update(descriptor_key_differences(decoded_b[1], decoded_a[1]))
                continue
        other.append(f"message {index} ({channel_b.topic}) differs")
    records_b = list(mcap_records(before, [], messages=False))
    records_a = list(mcap_records(after, rewrites, messages=False))
    for index, (b, a) in enumerate(itertools.zip_longest(records_b, records_a)):
        if b == a:
            continue
        if b is not None and a is not None and b[0] == a[0] == "metadata" and b[1] == a[1]:
            fields_b: dict[str, bytes] = dict(b[2])
            fields_a: dict[str, bytes] = dict(a[2])
            for key in sorted(set(fields_b) | set(fields_a)):
                _compare_metadata_text(fields_b.get(key, b"").decode("utf-8"),
                                       fields_a.get(key, b"").decode("utf-8"),
                                       f"metadata record {b[1]}.{key}", descriptor, other)
            continue
        other.append(f"record {index} ({(b or a)[0]}) differs")
    return FieldComparison(descriptor, other)


def same_up_to_identity(before: Path, after: Path, *, identity_before: RunIdentity,
                        identity_after: RunIdentity) -> bool:
    """Whether two bag files differ only in the run identity they carry."""
    rewrites = identity_after.rewrites_to(identity_before)
    if before.suffix == ".mcap":
        missing = object()
        return all(b == a for b, a in itertools.zip_longest(
            mcap_records(before, []), mcap_records(after, rewrites), fillvalue=missing))
    return before.read_bytes() == _rewrite(after.read_bytes(), rewrites)


@dataclass(frozen=True)
class BagComparison:
    """Trial directories or files that differ, and how many files were equal and how."""

    differences: list[str]
    identical_files: int
    identical_up_to_identity: int
    allowed: Mapping[str, Mapping[str, int]] = field(default_factory=dict)
    """Allowed descriptor key → how it differed → in how many files (those files count in
    neither figure above)."""


def compare_bags(before_dir: Path, after_dir: Path, *, identity_before: RunIdentity,
                 identity_after: RunIdentity, allow_descriptor: frozenset[str] = frozenset()
                 ) -> BagComparison:
    """Compare every bag file of two sweep directories (see the module docstring)."""
    allowed: dict[str, dict[str, int]] = {}
    before, after = bag_digests(before_dir), bag_digests(after_dir)
    found = [f"{trial}: bag only in before" for trial in sorted(set(before) - set(after))]
    found += [f"{trial}: bag only in after" for trial in sorted(set(after) - set(before))]
    identical = up_to_identity = 0
    for trial in sorted(set(before) & set(after)):
        files_b, files_a = before[trial], after[trial]
        for name in sorted(set(files_b) | set(files_a)):
            if name not in files_a:
                found.append(f"{trial}/{name}: only in before")
            elif name not in files_b:
                found.append(f"{trial}/{name}: only in after")
            elif files_b[name] == files_a[name]:
                identical += 1
            elif Path(name).suffix not in FIELD_FILES:
                if same_up_to_identity(before_dir / trial / name, after_dir / trial / name,
                                       identity_before=identity_before,
                                       identity_after=identity_after):
                    up_to_identity += 1
                else:
                    found.append(f"{trial}/{name}: bytes differ")
            else:
                fields = compare_fields(before_dir / trial / name, after_dir / trial / name,
                                        rewrites=identity_after.rewrites_to(identity_before))
                not_allowed = {k: v for k, v in fields.descriptor.items()
                               if k not in allow_descriptor}
                if fields.other or not_allowed:
                    details = [*fields.other[:3], *(f"descriptor {k}: {v}" for k, v in
                                                    not_allowed.items())]
                    found.append(f"{trial}/{name}: bytes differ: {'; '.join(details)}")
                elif not fields.descriptor:  # equal field by field: the run identity only
                    up_to_identity += 1
                else:  # only allowed descriptor keys differ
                    for key, how in fields.descriptor.items():
                        counts = allowed.setdefault(key, {})
                        counts[how] = counts.get(how, 0) + 1
    return BagComparison(found, identical, up_to_identity, allowed)


def load_summary(sweep_dir: Path) -> dict[str, Any]:
    """summary.json of a sweep directory."""
    summary_path = sweep_dir / SUMMARY_NAME
    if not summary_path.is_file():
        raise CompareError(f"{sweep_dir}: no {SUMMARY_NAME} (not a sweep directory)")
    summary: dict[str, Any] = json.loads(summary_path.read_text(encoding="utf-8"))
    return summary


def run_identity(sweep_dir: Path, summary: Mapping[str, Any]) -> RunIdentity:
    """The sweep id and directory the bags of a sweep carry (the directory as the sweep
    wrote it into its records' ``bag`` paths, which the bags' ``bag_dir`` repeats)."""
    bags = [record.get("bag") for record in summary.get("trials", [])
            if isinstance(record, Mapping)]
    written = next((str(Path(bag).parent) for bag in bags if isinstance(bag, str)), None)
    return RunIdentity(sweep_id=str(summary.get("sweep_id", "")),
                       directory=written or str(sweep_dir.resolve()))


def is_allowed(difference: str, allow: Sequence[str]) -> bool:
    """Whether a summary difference (``path: …``) is at or below one of the allowed paths."""
    path = difference.split(": ", 1)[0]
    return any(path == a or path.startswith((f"{a}.", f"{a}[")) for a in allow)


def compare(before_dir: Path, after_dir: Path, *,
            allow_descriptor: frozenset[str] = frozenset()
            ) -> tuple[list[str], BagComparison]:
    """Summary differences and the bag comparison of two sweep directories."""
    summary_b = load_summary(before_dir)
    summary_a = load_summary(after_dir)
    summary_diff = json_differences(comparable_summary(summary_b), comparable_summary(summary_a))
    bags = compare_bags(before_dir, after_dir,
                        identity_before=run_identity(before_dir, summary_b),
                        identity_after=run_identity(after_dir, summary_a),
                        allow_descriptor=allow_descriptor)
    return summary_diff, bags


def _print_listed(kind: str, differences: Sequence[str]) -> None:
    print(f"{kind}: {len(differences)} difference(s)")
    for line in differences[:MAX_LISTED]:
        print(f"  {line}")
    if len(differences) > MAX_LISTED:
        print(f"  ... and {len(differences) - MAX_LISTED} more")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tools.compare_sweeps",
        description="Exit 0 if two sweep directories hold the same summary.json results "
                    "and byte-identical bags, 1 if not (differences listed).")
    parser.add_argument("before", type=Path, help="sweep directory (holds summary.json)")
    parser.add_argument("after", type=Path, help="sweep directory to compare with it")
    parser.add_argument("--allow-descriptor", action="append", default=[], metavar="KEY",
                        help="a trial-descriptor key that may differ (repeatable; listed "
                             "with its difference and the number of files)")
    parser.add_argument("--allow-summary", action="append", default=[], metavar="PATH",
                        help="a summary.json field that may differ, with everything below it "
                             "(repeatable; e.g. extra.request.arm_definitions)")
    args = parser.parse_args(argv)
    try:
        all_summary_diff, bags = compare(args.before, args.after,
                                         allow_descriptor=frozenset(args.allow_descriptor))
    except CompareError as error:
        print(f"compare_sweeps: {error}", file=sys.stderr)
        return 2
    summary_diff = [d for d in all_summary_diff if not is_allowed(d, args.allow_summary)]
    allowed_summary = [d for d in all_summary_diff if is_allowed(d, args.allow_summary)]
    if allowed_summary:
        _print_listed("summary.json, allowed", allowed_summary)
    if bags.allowed:
        files = max(sum(c.values()) for c in bags.allowed.values())
        print(f"bags, allowed: {files} file(s) identical but for the descriptor keys "
              f"{', '.join(sorted(bags.allowed))} (every other message and field equal):")
        for key, hows in sorted(bags.allowed.items()):
            for how, count in sorted(hows.items()):
                print(f"  {key}: {how} in {count} file(s)")
    if not summary_diff and not bags.differences:
        print(f"identical: summary.json results; {bags.identical_files} bag files byte for "
              f"byte, {bags.identical_up_to_identity} identical up to the run's sweep id and "
              "directory" + (", the rest but for what was allowed" if bags.allowed
                             or allowed_summary else ""))
        return 0
    if summary_diff:
        _print_listed("summary.json", summary_diff)
    if bags.differences:
        _print_listed("bags", bags.differences)
        summary_b, summary_a = load_summary(args.before), load_summary(args.after)
        if len(run_identity(args.before, summary_b).directory) != len(
                run_identity(args.after, summary_a).directory):
            print("  (the sweep directories' paths differ in length, so the directory each "
                  "bag names could not be substituted: compare runs in directories of equal "
                  "path length)")
    return 1


if __name__ == "__main__":
    sys.exit(main())
