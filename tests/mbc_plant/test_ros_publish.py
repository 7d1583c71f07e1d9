"""ros_publish.raw_publishers: the same messages, bytes and order as ``Publisher.publish``
message by message, and the publishers' handles held only for the block."""

from __future__ import annotations

import time
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.exceptions import InvalidHandle
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from mbc_plant import rig_topics as rt
from mbc_plant.ros_publish import raw_publishers
from mbc_plant.ros_take import take_queued
from tests.ros_harness import ros_test_graph
from tests.strategies import ros_text

pytestmark = [pytest.mark.ros]

TOPICS = ("/publish/a", "/publish/b")


def _received(subs: list[Any], want: int) -> list[list[bytes]]:
    """``want`` messages from each subscription, taken raw (nobody spins: only we take),
    and then nothing more."""
    got: list[list[bytes]] = [[] for _ in subs]
    deadline = time.monotonic() + 10.0
    while any(len(box) < want for box in got) and time.monotonic() < deadline:
        for box, sub in zip(got, subs, strict=True):
            box.extend(take_queued(sub, limit=want - len(box)))
        time.sleep(0.001)
    assert all(take_queued(sub, limit=1) == [] for sub in subs)
    return got


@pytest.fixture(scope="module")
def two_topics(ros_domain_id: int) -> Any:
    with ros_test_graph(domain_id=ros_domain_id, executor_kind="single") as graph:
        talker, listener = graph.create_node("talker"), graph.create_node("listener")
        publishers = [talker.create_publisher(String, name, rt.stream_qos()) for name in TOPICS]
        subs = [listener.create_subscription(String, name, lambda _m: None, rt.stream_qos(),
                                             raw=True) for name in TOPICS]
        graph.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers),
                         timeout_s=20.0, what="both topics matched")
        yield graph, publishers, subs


@settings(max_examples=25, deadline=None)
@given(texts=st.lists(st.tuples(ros_text(max_size=40), ros_text(max_size=40)), max_size=60))
def test_raw_publishers_deliver_what_publish_delivers(two_topics: Any,
                                                      texts: list[tuple[str, str]]) -> None:
    _graph, publishers, subs = two_topics
    rows = [tuple(serialize_message(String(data=t)) for t in row) for row in texts]
    for row in rows:  # the reference: rclpy's Publisher.publish, message by message
        for publisher, data in zip(publishers, row, strict=True):
            publisher.publish(data)
    expected = _received(subs, len(rows))
    with raw_publishers(*publishers) as (publish_a, publish_b):
        for a, b in rows:
            publish_a(a)
            publish_b(b)
    got = _received(subs, len(rows))
    assert got == expected == [[row[0] for row in rows], [row[1] for row in rows]]


def test_a_publisher_destroyed_inside_the_block_goes_when_the_block_ends(
        ros_domain_id: int) -> None:
    with ros_test_graph(domain_id=ros_domain_id, executor_kind="single") as graph:
        talker, listener = graph.create_node("held_talker"), graph.create_node("held_listener")
        publisher = talker.create_publisher(String, "/publish/held", rt.stream_qos())
        sub = listener.create_subscription(String, "/publish/held", lambda _m: None,
                                           rt.stream_qos(), raw=True)
        graph.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout_s=20.0,
                         what="the listener matched")
        data = serialize_message(String(data="held"))
        with raw_publishers(publisher) as (publish,):
            publisher.handle.destroy_when_not_in_use()  # as Node.destroy_publisher does
            publish(data)  # still held: the destruction waits for the block
        with pytest.raises(InvalidHandle):  # destroyed once the block let go of it
            publisher.publish(data)
        assert take_queued(sub, limit=5) == [data]
