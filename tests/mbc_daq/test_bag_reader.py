"""mbc_daq.bag.reader: the exact bytes and log times back, and bags that are incomplete
(a killed writer, a truncated MCAP file, wrong counts) recognised as such.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from mbc_daq.bag import (
    IncompleteBagError,
    bag_is_complete,
    check_bag,
    iter_bag_messages,
    read_bag_metadata,
)
from tests.mbc_daq._bags import F64_ARRAY, Recorded, log_time_sorted


def test_reader_returns_the_exact_bytes_and_log_times(recorded: Recorded) -> None:
    by_time = list(iter_bag_messages(recorded.bag_dir))
    assert [(m.topic, m.type_name, m.cdr_bytes, m.log_time_ns) for m in by_time] == \
        [(s.topic, s.type_name, s.data, s.log_time_ns) for s in log_time_sorted(recorded.sent)]
    in_file_order = list(iter_bag_messages(recorded.bag_dir, log_time_order=False))
    assert [(m.topic, m.cdr_bytes, m.log_time_ns) for m in in_file_order] == \
        [(s.topic, s.data, s.log_time_ns) for s in recorded.sent]
    imu_only = list(iter_bag_messages(recorded.bag_dir, topics=["/glink/imu"]))
    assert [m.cdr_bytes for m in imu_only] == \
        [s.data for s in log_time_sorted(recorded.sent) if s.topic == "/glink/imu"]
    assert any(a.log_time_ns > b.log_time_ns
               for a, b in zip(recorded.sent, recorded.sent[1:], strict=False)), \
        "the fixture must write out of log-time order for the ordering check to mean anything"


def test_complete_bag_is_reported_complete(recorded: Recorded) -> None:
    status = check_bag(recorded.bag_dir)
    assert status.complete, status.reason
    assert bag_is_complete(recorded.bag_dir)
    assert not any(p.name.endswith(".tmp") for p in recorded.bag_dir.iterdir())


def test_killed_writer_leaves_a_recognisably_incomplete_bag(tmp_path: Path) -> None:
    bag_dir = tmp_path / "killed"
    script = textwrap.dedent(f"""
        import os
        from rclpy.qos import QoSProfile
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Float64MultiArray
        from mbc_daq.bag import Rosbag2McapWriter
        bag = Rosbag2McapWriter({str(bag_dir)!r}, chunk_size_bytes=2048)
        bag.add_topic("/x", "{F64_ARRAY}", qos=QoSProfile(depth=10))
        for k in range(3000):
            bag.write("/x", serialize_message(Float64MultiArray(data=[float(k)])), k * 1000)
        os._exit(0)  # killed: no close(), no flush, no footer
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr.decode()
    assert (bag_dir / "killed_0.mcap").is_file()
    assert not (bag_dir / "metadata.yaml").exists()
    status = check_bag(bag_dir)
    assert not status.complete and "metadata.yaml" in status.reason
    assert not bag_is_complete(bag_dir)
    with pytest.raises(IncompleteBagError):
        list(iter_bag_messages(bag_dir))
    with pytest.raises(IncompleteBagError):
        read_bag_metadata(bag_dir)
    salvaged = list(iter_bag_messages(bag_dir, require_complete=False))
    assert 0 < len(salvaged) < 3000
    # decoded, not compared as bytes: rclpy's serializer leaves the alignment padding
    # uninitialised, so the writer process's bytes need not be this process's
    assert [list(deserialize_message(m.cdr_bytes, Float64MultiArray).data)
            for m in salvaged] == [[float(k)] for k in range(len(salvaged))]
    assert [m.log_time_ns for m in salvaged] == [k * 1000 for k in range(len(salvaged))]


def _copy_bag(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_truncated_mcap_or_wrong_counts_make_a_bag_incomplete(
        recorded: Recorded, tmp_path: Path) -> None:
    truncated = _copy_bag(recorded.bag_dir, tmp_path / "trial_m1_rz1_trunc")
    mcap_file = truncated / "trial_m1_rz1_0.mcap"
    with open(mcap_file, "r+b") as f:
        f.truncate(mcap_file.stat().st_size - 100)
    assert not bag_is_complete(truncated)

    miscounted = _copy_bag(recorded.bag_dir, tmp_path / "trial_m1_rz1_count")
    meta = miscounted / "metadata.yaml"
    text = meta.read_text()
    meta.write_text(text.replace(f"  message_count: {len(recorded.sent)}\n",
                                 f"  message_count: {len(recorded.sent) + 1}\n", 1))
    status = check_bag(miscounted)
    assert not status.complete and "metadata.yaml says" in status.reason

    garbled = _copy_bag(recorded.bag_dir, tmp_path / "trial_m1_rz1_garbled")
    (garbled / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    assert not bag_is_complete(garbled)
    assert not bag_is_complete(tmp_path / "does_not_exist")

