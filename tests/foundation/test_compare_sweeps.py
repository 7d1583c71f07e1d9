"""tools/compare_sweeps.py: equal sweeps compare equal; each kind of difference is found."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.writer import Writer
from mcap_ros2.writer import Writer as Ros2Writer

from tools.compare_sweeps import (
    BagComparison,
    comparable_summary,
    compare,
    json_differences,
    main,
)


def _summary(tmp: Path, *, rms: float = 1.25, wall: float = 10.0, sweep_id: str = "a"
             ) -> dict[str, Any]:
    return {
        "sweep_id": sweep_id,
        "trials": [{"trial_id": "T1", "rms_mps2": rms, "bag": str(tmp / "T1")},
                   {"trial_id": "T2", "rms_mps2": 2.0, "bag": str(tmp / "T2")}],
        "extra": {"wall_time_s": wall, "us_per_tick": wall * 3, "jobs": 1,
                  "executor": "events", "ticks_run": 400},
        "schema_version": 1,
    }


def _write_sweep(root: Path, *, summary: dict[str, Any] | None = None,
                 payload: bytes = b"\x00mcap\x01", suffix: str = ".bin") -> Path:
    root.mkdir()
    for trial in ("T1", "T2"):
        (root / trial).mkdir()
        (root / trial / "metadata.yaml").write_text(f"trial: {trial}\n")
        (root / trial / f"{trial}_0{suffix}").write_bytes(payload + trial.encode())
    (root / "summary.json").write_text(json.dumps(summary or _summary(root)))
    return root


def test_same_results_in_other_directories_of_another_run_are_identical(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _write_sweep(tmp_path / "before")
    after = _write_sweep(tmp_path / "after",
                         summary=_summary(tmp_path / "after", wall=99.0, sweep_id="b"))
    assert compare(before, after) == ([], BagComparison([], 4, 0))
    assert main([str(before), str(after)]) == 0
    assert "identical: summary.json results; 4 bag files byte for byte, 0 identical up to" in (
        capsys.readouterr().out)


def test_one_changed_byte_in_one_bag_is_found(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    before = _write_sweep(tmp_path / "before")
    after = _write_sweep(tmp_path / "after", payload=b"\x00mcap\x02")
    summary_diff, bags = compare(before, after)
    assert summary_diff == []
    assert bags.differences == ["T1/T1_0.bin: bytes differ", "T2/T2_0.bin: bytes differ"]
    assert main([str(before), str(after)]) == 1
    assert "bags: 2 difference(s)" in capsys.readouterr().out


def test_a_missing_bag_and_a_missing_file_are_found(tmp_path: Path) -> None:
    before = _write_sweep(tmp_path / "before")
    after = _write_sweep(tmp_path / "after")
    (after / "T2" / "T2_0.bin").unlink()
    for child in (after / "T1").iterdir():
        child.unlink()
    (after / "T1").rmdir()
    _, bags = compare(before, after)
    assert bags.differences == ["T1: bag only in before", "T2/T2_0.bin: only in before"]


def test_a_changed_result_is_named_by_trial_and_field(tmp_path: Path) -> None:
    before = _write_sweep(tmp_path / "before")
    after = _write_sweep(tmp_path / "after", summary=_summary(tmp_path / "after", rms=1.5))
    summary_diff, bags = compare(before, after)
    assert summary_diff == ["trials[T1].rms_mps2: 1.25 != 1.5"]
    assert bags.differences == []


def test_an_int_for_a_float_is_a_difference_and_results_in_extra_count() -> None:
    assert json_differences({"x": 1.0}, {"x": 1}) == ["x: 1.0 != 1"]
    before = comparable_summary({"extra": {"ticks_run": 400, "wall_time_s": 1.0}})
    after = comparable_summary({"extra": {"ticks_run": 401, "wall_time_s": 2.0}})
    assert json_differences(before, after) == ["extra.ticks_run: 400 != 401"]


def test_a_bag_at_another_trial_id_is_a_difference(tmp_path: Path) -> None:
    before = comparable_summary({"trials": [{"trial_id": "T1", "bag": "/a/T1"}]})
    after = comparable_summary({"trials": [{"trial_id": "T1", "bag": "/b/T9"}]})
    assert json_differences(before, after) == ["trials[T1].bag: 'T1' != 'T9'"]


def test_a_directory_without_summary_is_refused_with_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sweep = _write_sweep(tmp_path / "sweep")
    assert main([str(sweep), str(tmp_path)]) == 2
    assert "no summary.json (not a sweep directory)" in capsys.readouterr().err


def _write_mcap(path: Path, *, descriptor: str, data: bytes, chunk_size: int) -> None:
    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(name="T", encoding="ros2msg", data=b"string data")
        channel = writer.register_channel(topic="/mbc/trial", message_encoding="cdr",
                                          schema_id=schema)
        writer.add_message(channel, log_time=5, publish_time=5, sequence=0,
                           data=descriptor.encode() + data)
        writer.add_metadata("rosbag2", {"serialized_metadata": descriptor})
        writer.finish()


def _mcap_sweep(root: Path, *, sweep_id: str, data: bytes = b"x", chunk_size: int = 1024
                ) -> Path:
    root.mkdir()
    (root / "T1").mkdir()
    descriptor = json.dumps({"sweep_id": sweep_id, "bag_dir": str(root / "T1")})
    (root / "T1" / "metadata.yaml").write_text(f"mbc_trial: {descriptor!r}\n")
    _write_mcap(root / "T1" / "T1_0.mcap", descriptor=descriptor, data=data,
                chunk_size=chunk_size)
    summary = {"sweep_id": sweep_id, "trials": [{"trial_id": "T1", "bag": str(root / "T1")}]}
    (root / "summary.json").write_text(json.dumps(summary))
    return root


def test_bags_that_differ_only_in_the_run_they_name_are_identical_up_to_it(
        tmp_path: Path) -> None:
    # Another run: another sweep id and directory (of equal length) and another chunking.
    before = _mcap_sweep(tmp_path / "run-a", sweep_id="20261216-201230-graph")
    after = _mcap_sweep(tmp_path / "run-b", sweep_id="20261216-211554-graph", chunk_size=64)
    assert compare(before, after) == ([], BagComparison([], 0, 2))


def test_a_changed_message_is_still_found_when_the_run_identity_differs(tmp_path: Path) -> None:
    before = _mcap_sweep(tmp_path / "run-a", sweep_id="20261216-201230-graph")
    after = _mcap_sweep(tmp_path / "run-b", sweep_id="20261216-211554-graph", data=b"y")
    _, bags = compare(before, after)
    assert bags.differences == ["T1/T1_0.mcap: bytes differ: message 0 (/mbc/trial) differs"]
    assert bags.identical_up_to_identity == 1  # metadata.yaml


def test_directories_of_other_lengths_are_named_as_the_reason(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _mcap_sweep(tmp_path / "run-a", sweep_id="20261216-201230-graph")
    after = _mcap_sweep(tmp_path / "run-bb", sweep_id="20261216-211554-graph")
    assert main([str(before), str(after)]) == 1
    assert "paths differ in length" in capsys.readouterr().out


DIAGNOSTIC_STATUS = """byte level
string name
string message
string hardware_id
diagnostic_msgs/KeyValue[] values
================================================================================
MSG: diagnostic_msgs/KeyValue
string key
string value
"""


def _descriptor_sweep(root: Path, *, descriptor: dict[str, str], imu: bytes = b"1") -> Path:
    """One trial bag as the rig writes it: the descriptor as a real DiagnosticStatus on
    /mbc/trial and as custom_data JSON in metadata.yaml; one more message on /glink/imu."""
    root.mkdir()
    (root / "T1").mkdir()
    descriptor = {**descriptor, "sweep_id": root.name, "bag_dir": str(root / "T1")}
    metadata = {"rosbag2_bagfile_information": {"version": 9, "custom_data": {
        "mbc_trial": json.dumps(descriptor), "mbc_rms_mps2": "0.5"}}}
    (root / "T1" / "metadata.yaml").write_text(yaml.safe_dump(metadata), encoding="utf-8")
    with (root / "T1" / "T1_0.mcap").open("wb") as stream:
        writer = Ros2Writer(stream)
        status = writer.register_msgdef("diagnostic_msgs/DiagnosticStatus", DIAGNOSTIC_STATUS)
        writer.write_message("/mbc/trial", status, {
            "level": 0, "name": "T1", "message": "trial T1", "hardware_id": root.name,
            "values": [{"key": k, "value": v} for k, v in descriptor.items()]},
            log_time=0, publish_time=0)
        other = writer.register_msgdef("std_msgs/String", "string data")
        writer.write_message("/glink/imu", other, {"data": imu.decode()}, log_time=1,
                             publish_time=1)
        writer.finish()
    summary = {"sweep_id": root.name, "trials": [{"trial_id": "T1", "bag": str(root / "T1")}],
               "extra": {"request": {"arms": ["L363"]}}}
    (root / "summary.json").write_text(json.dumps(summary))
    return root


V1 = {"descriptor_version": "1", "trial_id": "T1", "t_m_s": "1.0"}
V2 = {"descriptor_version": "2", "trial_id": "T1", "t_m_s": "1.0", "arm_definition": "{}"}


def test_descriptor_keys_are_compared_one_by_one_and_can_be_allowed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # runs of other directory lengths: the descriptor's sweep_id and bag_dir name the run
    before = _descriptor_sweep(tmp_path / "v1", descriptor=V1)
    after = _descriptor_sweep(tmp_path / "v2-run", descriptor=V2)
    _, bags = compare(before, after)
    assert bags.differences == [
        "T1/T1_0.mcap: bytes differ: descriptor arm_definition: only in after; descriptor "
        "descriptor_version: '1' != '2'",
        "T1/metadata.yaml: bytes differ: descriptor arm_definition: only in after; descriptor "
        "descriptor_version: '1' != '2'"]
    _, bags = compare(before, after,
                      allow_descriptor=frozenset({"arm_definition", "descriptor_version"}))
    assert bags.differences == []
    assert bags.allowed == {"arm_definition": {"only in after": 2},
                            "descriptor_version": {"'1' != '2'": 2}}
    assert main([str(before), str(after), "--allow-descriptor", "arm_definition",
                 "--allow-descriptor", "descriptor_version"]) == 0
    out = capsys.readouterr().out
    assert "bags, allowed: 2 file(s) identical but for the descriptor keys arm_definition, " \
           "descriptor_version (every other message and field equal)" in out
    # one allowed key is not enough
    assert main([str(before), str(after), "--allow-descriptor", "arm_definition"]) == 1


def test_a_changed_message_beside_an_allowed_descriptor_change_is_found(tmp_path: Path) -> None:
    before = _descriptor_sweep(tmp_path / "v1", descriptor=V1)
    after = _descriptor_sweep(tmp_path / "v2", descriptor=V2, imu=b"2")
    _, bags = compare(before, after,
                      allow_descriptor=frozenset({"arm_definition", "descriptor_version"}))
    assert bags.differences == ["T1/T1_0.mcap: bytes differ: message 1 (/glink/imu) differs"]
    changed = {**V2, "t_m_s": "1.5"}  # and a descriptor key that is not allowed
    after2 = _descriptor_sweep(tmp_path / "v3", descriptor=changed)
    _, bags = compare(before, after2,
                      allow_descriptor=frozenset({"arm_definition", "descriptor_version"}))
    assert [d.split(": ", 1)[1] for d in bags.differences] == [
        "bytes differ: descriptor t_m_s: '1.0' != '1.5'"] * 2


def test_summary_fields_can_be_allowed_by_path(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    before = _descriptor_sweep(tmp_path / "20261216-201230-graph", descriptor=V1)
    after = _descriptor_sweep(tmp_path / "20261216-211554-graph", descriptor=V1)
    summary = json.loads((after / "summary.json").read_text())
    summary["extra"]["request"]["arm_definitions"] = {"L363": {"length_m": 0.363}}
    (after / "summary.json").write_text(json.dumps(summary))
    assert main([str(before), str(after)]) == 1
    assert main([str(before), str(after), "--allow-summary",
                 "extra.request.arm_definitions"]) == 0
    assert "extra.request.arm_definitions: only in after" in capsys.readouterr().out
    assert main([str(before), str(after), "--allow-summary", "extra.request.arm"]) == 1
