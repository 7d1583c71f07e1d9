"""mbc_daq.bag.metadata: metadata.yaml (version 9) and its yaml-cpp layout, read back with
PyYAML (an independent parser); the one "is this a bag?" predicate.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mbc_daq.bag import (
    BagExistsError,
    QosDescription,
    Rosbag2McapWriter,
    is_bag_dir,
    is_bag_file,
    read_bag_metadata,
)
from mbc_daq.bag.metadata import (
    BagMetadata,
    FileInfo,
    TopicInfo,
    dump_yaml,
    dump_yaml_by_shape,
)
from tests.mbc_daq._bags import JAZZY, Recorded
from tests.strategies import utf8_characters, utf8_text

V9_KEYS = [
    "version", "storage_identifier", "duration", "starting_time", "message_count",
    "topics_with_message_count", "compression_format", "compression_mode",
    "relative_file_paths", "files", "custom_data", "ros_distro",
]


def test_metadata_yaml_has_every_v9_field_with_correct_values(recorded: Recorded) -> None:
    doc = yaml.safe_load((recorded.bag_dir / "metadata.yaml").read_text())
    assert list(doc) == ["rosbag2_bagfile_information"]
    info = doc["rosbag2_bagfile_information"]
    assert list(info) == V9_KEYS
    t_min = min(s.log_time_ns for s in recorded.sent)
    t_max = max(s.log_time_ns for s in recorded.sent)
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["duration"] == {"nanoseconds": t_max - t_min}
    assert info["starting_time"] == {"nanoseconds_since_epoch": t_min}
    assert info["message_count"] == len(recorded.sent)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["trial_m1_rz1_0.mcap"]
    assert info["files"] == [{
        "path": "trial_m1_rz1_0.mcap",
        "starting_time": {"nanoseconds_since_epoch": t_min},
        "duration": {"nanoseconds": t_max - t_min},
        "message_count": len(recorded.sent)}]
    assert info["custom_data"] == recorded.custom_data
    assert info["ros_distro"] == "jazzy"
    topics = info["topics_with_message_count"]
    assert [t["topic_metadata"]["name"] for t in topics] == \
        ["/clock", "/profile/command", "/plant/joint_states", "/glink/imu"]
    for entry in topics:
        assert list(entry) == ["topic_metadata", "message_count"]
        meta = entry["topic_metadata"]
        assert list(meta) == ["name", "type", "serialization_format", "offered_qos_profiles",
                              "type_description_hash"]
        sent = [s for s in recorded.sent if s.topic == meta["name"]]
        assert entry["message_count"] == len(sent)
        assert meta["type"] == sent[0].type_name
        assert meta["serialization_format"] == "cdr"
        assert meta["offered_qos_profiles"] == recorded.qos[meta["name"]]
        assert meta["type_description_hash"] == JAZZY.hash_rihs01(meta["type"])
    parsed = read_bag_metadata(recorded.bag_dir)
    assert parsed.to_dict() == info


def test_metadata_yaml_layout_is_yaml_cpp_block_style(recorded: Recorded) -> None:
    text = (recorded.bag_dir / "metadata.yaml").read_text()
    assert text.startswith("rosbag2_bagfile_information:\n  version: 9\n"
                           "  storage_identifier: mcap\n  duration:\n    nanoseconds: ")
    assert "\n  topics_with_message_count:\n    - topic_metadata:\n        name: /clock\n" \
        in text
    assert "\n        offered_qos_profiles:\n          - history: keep_last\n" \
           "            depth: 1\n" in text
    assert '\n  compression_format: ""\n  compression_mode: ""\n' in text
    assert text.endswith("\n  ros_distro: jazzy\n")


def test_metadata_yaml_of_a_rig_bag_is_the_text_rosbag2_writes() -> None:
    """The whole file for one topic and a descriptor in custom_data: the bytes the rig's bags
    have had since the first release (the emitter must never change them)."""
    meta = BagMetadata(
        duration_ns=4_000_000_000, starting_time_ns=0, message_count=3,
        topics=(TopicInfo(name="/mbc/trial", type="diagnostic_msgs/msg/DiagnosticStatus",
                          type_description_hash="RIHS01_b0e3", message_count=3,
                          offered_qos_profiles=(QosDescription(
                              depth=1, durability="transient_local"),)),),
        relative_file_paths=("t_0.mcap",),
        files=(FileInfo(path="t_0.mcap", starting_time_ns=0, duration_ns=4_000_000_000,
                        message_count=3),),
        custom_data={"mbc_trial": '{"trial_id": "t", "params": "{\\"r_n\\": 0.0}"}',
                     "mbc_saturation_count": "0"})
    qos = textwrap.indent(dump_yaml([QosDescription(depth=1, durability="transient_local")
                                     .to_v9_dict()]), " " * 10)
    assert meta.to_yaml() == textwrap.dedent("""\
        rosbag2_bagfile_information:
          version: 9
          storage_identifier: mcap
          duration:
            nanoseconds: 4000000000
          starting_time:
            nanoseconds_since_epoch: 0
          message_count: 3
          topics_with_message_count:
            - topic_metadata:
                name: /mbc/trial
                type: diagnostic_msgs/msg/DiagnosticStatus
                serialization_format: cdr
                offered_qos_profiles:
        {qos}
                type_description_hash: RIHS01_b0e3
              message_count: 3
          compression_format: ""
          compression_mode: ""
          relative_file_paths:
            - t_0.mcap
          files:
            - path: t_0.mcap
              starting_time:
                nanoseconds_since_epoch: 0
              duration:
                nanoseconds: 4000000000
              message_count: 3
          custom_data:
            mbc_trial: "{{\\"trial_id\\": \\"t\\", \\"params\\": \\"{{\\\\\\"r_n\\\\\\": 0.0}}\\"}}"
            mbc_saturation_count: "0"
          ros_distro: jazzy
        """).format(qos=qos)


def test_channel_qos_string_is_yaml_cpp_dump_layout() -> None:
    assert dump_yaml([QosDescription().to_v9_dict()]) == (
        "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"
        "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
        "  liveliness: system_default\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false")
    assert dump_yaml([]) == "[]"


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-(2**63), 2**64),
                    st.floats(allow_nan=False), utf8_text(max_size=12))


_trees = st.recursive(
    _scalars,
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(_scalars, children, max_size=4)),
    max_leaves=20)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_trees)
def test_yaml_emitter_round_trips_through_an_independent_parser(tree: Any) -> None:
    """Any tree of dicts (any scalar keys), lists and scalars, strings with any character
    UTF-8 can hold (NUL, line breaks, quotes, astral planes, YAML keywords...)."""
    text = dump_yaml(tree)
    assert text.isascii()
    assert yaml.safe_load(text) == tree


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_trees, st.dictionaries(utf8_text(max_size=30), _trees, max_size=3)))
def test_emitting_by_shape_is_emitting_the_whole_tree(tree: Any) -> None:
    assert dump_yaml_by_shape(tree) == dump_yaml(tree)


_indicator_led = st.tuples(
    st.sampled_from("#,[]{}&*!|>'\"%@`"),
    st.lists(st.one_of(utf8_characters(),
                       st.sampled_from('"\\\x00\x07\x85\xa0\u2028\ufeff: '))).map("".join)
).map("".join)
"""Strings the metadata emitter writes itself, double-quoted (any character UTF-8 can encode
— what a metadata.yaml can hold —, astral ones included, the escapes' characters often): a
bag's descriptor JSON is one."""


@settings(max_examples=300, deadline=None)
@given(st.one_of(_indicator_led, st.dictionaries(utf8_text(max_size=8),
                                                 st.lists(_indicator_led, max_size=3),
                                                 max_size=3)))
def test_an_indicator_led_string_is_written_as_the_emitter_writes_it(tree: Any) -> None:
    assert dump_yaml_by_shape({"k": tree}) == dump_yaml({"k": tree})


def test_a_descriptor_json_is_written_as_the_emitter_writes_it() -> None:
    """The custom_data value the emitter is spared: JSON with quotes and escaped quotes."""
    inner = json.dumps({"arm": "{\"x\": [1.5, -0.0]}", "path": "C:\\bags", "t": "é\n"})
    value = json.dumps({"trial_id": "L363-M1", "arm_definition": inner})
    assert dump_yaml_by_shape({"custom_data": {"mbc_trial": value}}) == \
        dump_yaml({"custom_data": {"mbc_trial": value}})


@pytest.mark.parametrize("tree", [
    {"mbcscalar0000000": 1}, {"k": "mbcscalar0000000", "j": [1, "x"]},
    {"a" * 200: {"b": []}, "c": {}}, {"k": True, "j": 1, "i": None, "h": 1.5},
    [["a", [True]], {"x\ny": "z"}], "bare", 7, None, {},
])
def test_emitting_by_shape_hand_cases(tree: Any) -> None:
    """A key holding the token text, a value holding it, a complex key, True beside 1, a
    scalar outside the shapes (float), a bare scalar, empty collections."""
    assert dump_yaml_by_shape(tree) == dump_yaml(tree)
    assert dump_yaml_by_shape(tree) == dump_yaml(tree)  # again, from the caches


@pytest.mark.parametrize("tree", [
    {"A\n": None}, {"key": "A\n"}, ["x\r"], "y", {"~": "null"}, {"a: b": "- c"},
    {"": ""}, "\U0001f600\x00\u2028", 1e16, float("-inf"), {"k": []}, [[], {}],
])
def test_yaml_emitter_quotes_what_needs_quoting(tree: Any) -> None:
    assert yaml.safe_load(dump_yaml(tree)) == tree


_long_text = st.lists(st.sampled_from(["word", " ", "\"", "\\", "\n", "é", "{", ": "]),
                      min_size=100, max_size=400).map("".join)
_text = st.one_of(utf8_text(max_size=20), _long_text)
_metadata = st.builds(
    BagMetadata,
    duration_ns=st.integers(0, 2**63 - 1), starting_time_ns=st.integers(0, 2**63 - 1),
    message_count=st.integers(0, 2**40),
    topics=st.lists(st.builds(
        TopicInfo, name=_text, type=_text, type_description_hash=_text,
        offered_qos_profiles=st.lists(st.builds(
            QosDescription, depth=st.integers(0, 2**64 - 1),
            deadline_ns=st.integers(0, 2**40)), max_size=2).map(tuple),
        message_count=st.integers(0, 2**40)), max_size=3).map(tuple),
    relative_file_paths=st.lists(_text, max_size=2).map(tuple),
    files=st.lists(st.builds(FileInfo, path=_text, starting_time_ns=st.integers(0, 2**63),
                             duration_ns=st.integers(0, 2**63),
                             message_count=st.integers(0, 2**40)), max_size=2).map(tuple),
    custom_data=st.dictionaries(_text, _text, max_size=4),
    compression_format=_text, ros_distro=_text)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_metadata)
def test_metadata_yaml_is_the_whole_document_emitted(metadata: BagMetadata) -> None:
    """metadata.yaml is the MCAP record's mapping indented under its key: the text the
    emitter gives for the whole document, for any strings (line breaks, quotes, escapes,
    non-ASCII, empty, long lines, keys that need quoting or a complex key)."""
    assert metadata.to_yaml() == dump_yaml(
        {"rosbag2_bagfile_information": metadata.to_dict()}) + "\n"
    assert metadata.serialized_metadata() == dump_yaml(metadata.to_dict())


@pytest.mark.parametrize("name, expected", [
    ("metadata.yaml", True), ("trial_0.mcap", True), (".metadata.yaml.1234.tmp", True),
    ("notes.txt", False), ("metadata.yml", False), (".metadata.yaml.1234", False),
])
def test_bag_file_names(tmp_path: Path, name: str, expected: bool) -> None:
    (tmp_path / name).write_bytes(b"x")
    assert is_bag_file(tmp_path / name) is expected


def test_a_directory_or_a_symlink_is_no_bag_file(tmp_path: Path) -> None:
    (tmp_path / "a.mcap").mkdir()
    (tmp_path / "real.txt").write_bytes(b"user data")
    (tmp_path / "b.mcap").symlink_to(tmp_path / "real.txt")
    assert not is_bag_file(tmp_path / "a.mcap")
    assert not is_bag_file(tmp_path / "b.mcap")


def test_bag_dir(tmp_path: Path) -> None:
    assert not is_bag_dir(tmp_path)
    (tmp_path / "trial_0.mcap").write_bytes(b"")
    assert is_bag_dir(tmp_path)
    assert not is_bag_dir(tmp_path / "trial_0.mcap")


def test_overwrite_leaves_a_symlinked_entry_alone(tmp_path: Path) -> None:
    # the writer's overwrite uses the predicate mbc_profiles.sweep.resume.remove_stale_bag
    # uses (it refused symlinks before; the writer's own copy accepted them)
    bag = tmp_path / "trial"
    bag.mkdir()
    (tmp_path / "user.txt").write_bytes(b"user data")
    (bag / "trial_0.mcap").symlink_to(tmp_path / "user.txt")
    with pytest.raises(BagExistsError, match="non-bag entries"):
        Rosbag2McapWriter(bag, overwrite=True)
    assert (bag / "trial_0.mcap").is_symlink()
