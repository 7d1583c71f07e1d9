"""server_ticks: a trial's command, encoded when it is loaded, goes out a slice of ticks at a
time as rclpy's bytes of the three tick messages, stamped t_k, and the unmatched tick topics
are named."""

from __future__ import annotations

import itertools
from typing import cast

import pytest
from geometry_msgs.msg import Vector3Stamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from mbc_plant import rig_topics as rt
from mbc_plant.core.rig import Rig
from mbc_plant.rig_cdr_encoders import clock_encoder, joint_state_encoder, speed_command_encoder
from mbc_plant.sim_time import tick_stamps
from mbc_profiles.core.command import CommandBlock, command_batch
from mbc_profiles.paper_design import paper_doe
from mbc_profiles.server_ticks import ENCODE_BLOCK_TICKS, TickPublisher
from tests.ros_harness import RosTestGraph


def _command_of_a_trial(t_r_s: float = 0.5) -> CommandBlock:
    trial = next(t for t in paper_doe(arms=["L363"]))
    return command_batch(trial.profile, rig=Rig(), t_r_s=t_r_s)


class _Sent:
    """A stand-in publisher and its handle (mbc_plant.ros_publish): keeps what is published
    while the handle is held."""

    def __init__(self) -> None:
        self.messages: list[bytes] = []
        self.held = 0

    @property
    def handle(self) -> _Sent:
        return self

    def __enter__(self) -> None:
        self.held += 1

    def __exit__(self, *exc: object) -> None:
        self.held -= 1

    def publish_raw(self, message: bytes) -> None:
        assert self.held, "published through a handle not held"
        self.messages.append(message)


COMMAND = _command_of_a_trial(t_r_s=3.0)
STAMPS = tick_stamps(len(COMMAND), Rig().control_rate_hz)


@settings(max_examples=25)
@given(cuts=st.lists(st.integers(0, len(COMMAND)), max_size=12))
def test_any_slicing_publishes_the_whole_trial_encoded_at_once(cuts: list[int]) -> None:
    """Slices of any length, across the encoding blocks' edges, give each tick the bytes of
    one encode_many over the whole trial, in order."""
    assert len(COMMAND) > 2 * ENCODE_BLOCK_TICKS  # the trial spans several blocks
    sent = [_Sent() for _ in range(3)]
    ticks = TickPublisher(clock=cast(Publisher, sent[0]), command=cast(Publisher, sent[1]),
                          reference=cast(Publisher, sent[2]))
    ticks.load(COMMAND, STAMPS)
    edges = [0, *sorted(cuts), len(COMMAND)]
    for start, stop in itertools.pairwise(edges):
        ticks.publish(start, stop)
    sec, nanosec = STAMPS
    assert sent[0].messages == list(clock_encoder().encode_many(sec, nanosec))
    assert sent[1].messages == list(speed_command_encoder(
        frame_id=rt.COMMAND_FRAME).encode_many(sec, nanosec, COMMAND.volts_v,
                                               COMMAND.dac_code, COMMAND.tick))
    assert sent[2].messages == list(joint_state_encoder(
        joint_name=rt.JOINT_NAME, fields=("position", "velocity")).encode_many(
        sec, nanosec, COMMAND.theta_rad, COMMAND.omega_radps))


@pytest.mark.ros
def test_a_slice_of_the_loaded_trial_is_published_as_the_three_tick_messages(
        ros_graph: RosTestGraph) -> None:
    server = ros_graph.create_node("server_ticks_test")
    listener = ros_graph.create_node("listener")
    got: dict[str, list[bytes]] = {rt.CLOCK: [], rt.SPEED_COMMAND: [], rt.REFERENCE: []}
    types = {rt.CLOCK: Clock, rt.SPEED_COMMAND: Vector3Stamped, rt.REFERENCE: JointState}
    for name, msg_type in types.items():
        listener.create_subscription(msg_type, name, got[name].append, rt.stream_qos(),
                                     raw=True)
    publishers = {name: server.create_publisher(msg_type, name, rt.stream_qos())
                  for name, msg_type in types.items()}
    ticks = TickPublisher(clock=publishers[rt.CLOCK], command=publishers[rt.SPEED_COMMAND],
                          reference=publishers[rt.REFERENCE])
    ros_graph.spin_until(lambda: all(p.get_subscription_count() == 1
                                     for p in publishers.values()),
                         timeout_s=10.0, what="the listener matched")
    command = _command_of_a_trial()
    stamps = tick_stamps(len(command), Rig().control_rate_hz)
    ticks.load(command, stamps)
    assert ticks.n_ticks == len(command)
    ticks.publish(3, 8)  # a slice that does not start at tick 0
    ticks.publish(8, 8)  # nothing
    ros_graph.spin_until(lambda: all(len(v) == 5 for v in got.values()), timeout_s=10.0,
                         what="5 ticks on each topic")
    for i, k in enumerate(range(3, 8)):
        sec, nanosec = int(stamps[0][k]), int(stamps[1][k])
        clock = deserialize_message(got[rt.CLOCK][i], Clock)
        assert (clock.clock.sec, clock.clock.nanosec) == (sec, nanosec)
        command_msg = deserialize_message(got[rt.SPEED_COMMAND][i], Vector3Stamped)
        assert command_msg.header.frame_id == rt.COMMAND_FRAME
        assert (command_msg.header.stamp.sec, command_msg.header.stamp.nanosec) == \
            (sec, nanosec)
        assert (command_msg.vector.x, command_msg.vector.y, command_msg.vector.z) == (
            command.volts_v[k], float(command.dac_code[k]), float(k))
        reference = deserialize_message(got[rt.REFERENCE][i], JointState)
        assert reference.name == [rt.JOINT_NAME]
        assert (list(reference.position), list(reference.velocity), list(reference.effort)) \
            == ([command.theta_rad[k]], [command.omega_radps[k]], [])
    with pytest.raises(IndexError, match="not ticks of the loaded trial"):
        ticks.publish(len(command) - 1, len(command) + 1)
    with pytest.raises(IndexError):
        ticks.publish(5, 4)


@pytest.mark.ros
def test_unmatched_names_each_tick_topic_short_of_its_subscribers(
        ros_graph: RosTestGraph) -> None:
    server = ros_graph.create_node("server_ticks_test")
    publishers = [server.create_publisher(t, n, rt.stream_qos()) for n, t in
                  ((rt.CLOCK, Clock), (rt.SPEED_COMMAND, Vector3Stamped),
                   (rt.REFERENCE, JointState))]
    ticks = TickPublisher(clock=publishers[0], command=publishers[1], reference=publishers[2])
    missing = ticks.unmatched()
    assert [m.split()[1] for m in missing] == [rt.CLOCK, rt.SPEED_COMMAND, rt.REFERENCE]
    spec = rt.topic_spec(rt.SPEED_COMMAND)
    assert missing[1] == (f"publisher {rt.SPEED_COMMAND} has 0 of {len(spec.subscribers)} "
                          f"matched subscriptions ({', '.join(spec.subscribers)})")
