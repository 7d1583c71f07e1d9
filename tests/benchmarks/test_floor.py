"""The transport floor (benchmarks/floor.py) mirrors the graph's I/O and delivers every message.

Not timed: tiny runs that check what the floor publishes, counts and reports, never how fast.
"""

from __future__ import annotations

import json

import pytest
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.context import Context
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, TimeReference

from benchmarks import floor
from benchmarks._common import BenchmarkError
from mbc_plant import rig_topics as rt


def test_progress_ticks_are_every_m_ticks_and_the_last() -> None:
    assert floor.progress_ticks(120, 50) == [49, 99, 119]
    assert floor.progress_ticks(100, 50) == [49, 99]
    assert floor.progress_ticks(3, 50) == [2]
    assert floor.progress_ticks(1, 1) == [0]


def test_expected_counts_of_a_run() -> None:
    counts = floor.expected_counts(300, 50)
    assert {t: counts[t] for t in floor.TICK_TOPICS} == dict.fromkeys(floor.TICK_TOPICS, 300)
    # 617 samples per 1000 ticks: sample j needs tick floor(j·1000/617) + 1 ≤ 299.
    assert {t: counts[t] for t in floor.SAMPLE_TOPICS} == dict.fromkeys(floor.SAMPLE_TOPICS, 185)
    assert counts[rt.GLINK_PROGRESS] == 6
    assert set(counts) == set(floor.COUNTED_TOPICS)


def test_a_short_or_long_count_fails_naming_the_topic() -> None:
    exact = floor.expected_counts(120, 50)
    floor.check_counts(dict(exact), n_ticks=120, progress_every=50, variant="raw")
    short = {**exact, rt.GLINK_IMU_FILTERED: exact[rt.GLINK_IMU_FILTERED] - 1}
    with pytest.raises(BenchmarkError, match=r"/glink/imu_filtered 73 of 74"):
        floor.check_counts(short, n_ticks=120, progress_every=50, variant="raw")
    long = {**exact, rt.CLOCK: 121}
    with pytest.raises(BenchmarkError, match=r"/clock 121 of 120"):
        floor.check_counts(long, n_ticks=120, progress_every=50, variant="typed")


def test_pre_encoded_messages_carry_their_own_stamps_and_values() -> None:
    b = floor.trial_bytes(1500)
    assert len(b.clock) == len(b.command) == len(b.reference) == len(b.joint) == \
        len(b.truth) == 1500
    assert len(b.imu) == len(b.filtered) == len(b.time_reference) == 925
    assert b.samples_through == [floor.samples_through(k) for k in range(1500)]
    k = 1234
    assert (deserialize_message(b.clock[k], Clock).clock.sec,
            deserialize_message(b.clock[k], Clock).clock.nanosec) == (1, 234_000_000)
    command = deserialize_message(b.command[k], Vector3Stamped)
    assert command.header.frame_id == rt.COMMAND_FRAME and command.vector.z == float(k)
    assert (command.header.stamp.sec, command.header.stamp.nanosec) == (1, 234_000_000)
    reference = deserialize_message(b.reference[k], JointState)
    assert list(reference.name) == [rt.JOINT_NAME] and list(reference.effort) == []
    assert reference.header.stamp.nanosec == 234_000_000
    joint = deserialize_message(b.joint[k], JointState)
    assert len(joint.position) == len(joint.velocity) == len(joint.effort) == 1
    truth = deserialize_message(b.truth[k], AccelStamped)
    assert truth.header.frame_id == rt.GLINK_FRAME and truth.header.stamp.sec == 1
    j = 924  # the last, at 924/617 s = 1.4975688816… s
    imu = deserialize_message(b.imu[j], Imu)
    assert (imu.header.stamp.sec, imu.header.stamp.nanosec) == (1, 497_568_882)
    assert imu.header.frame_id == rt.GLINK_FRAME and imu.linear_acceleration.z == 9.80665
    timeref = deserialize_message(b.time_reference[j], TimeReference)
    assert timeref.source == rt.TIME_REFERENCE_SOURCE
    assert (timeref.time_ref.sec, timeref.time_ref.nanosec) == (1, 497_568_882)



@pytest.mark.ros
@pytest.mark.parametrize("executor", ["events", "single"])
def test_every_variant_delivers_every_message(executor: str) -> None:
    # Odd sizes: the last tick is not a multiple of M, windows refill many times.
    n_ticks, window, every = 137, 20, 7
    out = floor.measure(n_ticks=n_ticks, executor=executor,  # private, like the sweep
                        window=window, progress_every=every, timeout_s=30.0)
    expected = floor.expected_counts(n_ticks, every)
    assert out["variant"] == "raw" and out["us_per_tick"] == out["variants"]["raw"]["us_per_tick"]
    assert out["typed_us_per_tick"] == out["variants"]["typed"]["us_per_tick"]
    for variant in floor.VARIANTS:
        result = out["variants"][variant]
        assert result["variant"] == variant and result["executor"] == executor
        assert result["messages"] == sum(expected.values())
        assert result["samples"] == floor.samples_through(n_ticks - 1) == 84
        # The server only gets past tick 20 if the analyzer reports (at most once per
        # progress tick, always the last one).
        assert 137 // window <= result["analyzer_reports"] <= len(
            floor.progress_ticks(n_ticks, every))
    for variant in ("raw", "publish"):
        result = out["variants"][variant]
        assert 1 <= result["plant_callbacks"] <= n_ticks
        assert 1 <= result["glink_callbacks"] <= n_ticks


class _DropsOneReference(floor._RawChain):
    """The raw chain with /mbc/reference of tick 3 never published."""

    def pump(self) -> None:
        limit = self._limit()
        for k in range(self.next_tick, limit):
            self.clock_pub.publish(self.bytes.clock[k])
            self.command_pub.publish(self.bytes.command[k])
            if k != 3:
                self.reference_pub.publish(self.bytes.reference[k])
        self.next_tick = max(self.next_tick, limit)


@pytest.mark.ros
def test_a_lost_message_stalls_the_floor_and_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    def dropping(context: Context, **kwargs: int) -> floor._Chain:
        return _DropsOneReference(context, **kwargs)
    monkeypatch.setitem(floor._CHAINS, "raw", dropping)
    # Counted, tick 3's gap looks filled by tick 4 until the end: the last report never comes.
    with pytest.raises(BenchmarkError, match=r"stalled at tick 54 of 60.*'/mbc/reference': 59,"):
        floor.run(variant="raw", n_ticks=60, window=20, progress_every=5,
                  timeout_s=1.0)


@pytest.mark.ros
def test_main_prints_one_json_line_with_a_public_domain(ros_domain_id: int,
                                                      capfd: pytest.CaptureFixture[str]) -> None:
    floor.main(["--ticks", "60", "--executor", "events", "--domain-id", str(ros_domain_id)])
    lines = capfd.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert out["executor"] == "events" and out["ticks"] == 60 and out["variant"] == "raw"
    assert set(out["variants"]) == {"raw", "publish", "typed"}
    assert out["us_per_tick"] > 0.0 and out["typed_us_per_tick"] > 0.0
    assert out["publish_us_per_tick"] == out["variants"]["publish"]["us_per_tick"]
    assert out["samples"] == floor.samples_through(59)
