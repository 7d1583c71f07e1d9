"""mbc_plant.drain_executor: every message taken once, in order, with rclpy's callback
signatures; timers, services and waking still served while messages keep coming."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from typing import Any

import pytest
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.task import Future
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from mbc_plant.drain_executor import POLL_S, DrainingExecutor
from mbc_plant.spin import spin_for, spin_until, spin_until_future_done
from tests.ros_harness import RosTestGraph

pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def drain(ros_graph: RosTestGraph) -> Any:
    executor = DrainingExecutor(context=ros_graph.context)
    yield executor
    executor.shutdown(timeout_sec=1.0)


def _collect(into: list[int]) -> Callable[[Any], None]:
    def collect(msg: Any) -> None:
        into.append(msg.data)

    return collect


def _matched(*pairs: tuple[Any, Any]) -> Any:
    return lambda: all(p.get_subscription_count() >= 1 and s.get_publisher_count() >= 1
                       for p, s in pairs)


def test_every_message_once_in_order_typed_raw_and_with_info(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("drained")
    typed: list[int] = []
    raw: list[int] = []
    infos: list[int] = []
    pub_a = node.create_publisher(Int64, "a", QOS)
    pub_b = node.create_publisher(Int64, "b", QOS)
    def on_typed(msg: Any) -> None:
        typed.append(msg.data)

    def on_raw(data: Any) -> None:
        raw.append(deserialize_message(data, Int64).data)

    def on_info(msg: Any, info: Any) -> None:  # rclpy passes the MessageInfo too
        assert info["source_timestamp"] > 0
        infos.append(msg.data)

    sub_a = node.create_subscription(Int64, "a", on_typed, QOS)
    sub_raw = node.create_subscription(Int64, "b", on_raw, QOS, raw=True)
    sub_info = node.create_subscription(Int64, "b", on_info, QOS)  # type: ignore[arg-type]
    drain.add_node(node)
    assert spin_until(drain, _matched((pub_a, sub_a), (pub_b, sub_raw), (pub_b, sub_info)),
                      timeout_s=10.0).done
    for k in range(300):  # all queued before the executor looks
        pub_a.publish(Int64(data=k))
        pub_b.publish(serialize_message(Int64(data=1000 + k)))
    drain.spin_once(timeout_sec=1.0)  # one take round drains every queue
    assert typed == list(range(300))
    assert raw == infos == list(range(1000, 1300))
    spin_for(drain, 0.05)
    assert len(typed) == len(raw) == len(infos) == 300  # nothing delivered twice


def test_timers_and_services_run_while_messages_keep_coming(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("busy")
    ping_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # 10 a round
    pub = node.create_publisher(Int64, "ping", ping_qos)
    pings: list[int] = []

    def echo(msg: Any) -> None:  # every message publishes the next: never idle
        pings.append(msg.data)
        pub.publish(Int64(data=msg.data + 1))

    sub = node.create_subscription(Int64, "ping", echo, ping_qos)
    fired: list[float] = []
    node.create_timer(0.01, lambda: fired.append(time.monotonic()))
    def poke(_request: Any, response: Any) -> Any:
        response.success = True
        return response

    node.create_service(Trigger, "poke", poke)
    client_node = ros_graph.create_node("poker")
    client = client_node.create_client(Trigger, "poke")
    drain.add_node(node)
    drain.add_node(client_node)
    assert spin_until(drain, lambda: _matched((pub, sub))() and client.service_is_ready(),
                      timeout_s=10.0).done
    pub.publish(Int64(data=0))
    response = client.call_async(Trigger.Request())
    start = time.monotonic()
    spin_for(drain, 0.3)
    assert len(pings) > 1000  # the echo loop ran the whole time
    assert response.done() and response.result().success  # served during it
    # the 10 ms timer fired throughout, at most a poll period (plus a round) late
    assert len(fired) >= 10
    assert fired[0] - start < 0.1
    gaps = [b - a for a, b in itertools.pairwise(fired)]
    assert max(gaps) < 0.01 + POLL_S + 0.05


def test_a_round_takes_at_most_the_history_depth_from_one_subscription(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("feeder")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Int64, "loop", qos)
    got: list[int] = []

    def feed(msg: Any) -> None:  # feeds its own topic
        got.append(msg.data)
        pub.publish(Int64(data=msg.data + 1))

    sub = node.create_subscription(Int64, "loop", feed, qos)
    drain.add_node(node)
    assert spin_until(drain, _matched((pub, sub)), timeout_s=10.0).done
    pub.publish(Int64(data=0))
    drain.spin_once(timeout_sec=1.0)
    # the round ended at the depth (10), not never; at most one more through the pass over
    # the wait set that follows a round when POLL_S has gone by since the last one
    assert got == list(range(len(got))) and 10 <= len(got) <= 11


def test_a_future_done_elsewhere_ends_spin_until_future_done(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("waker")
    future: Future = Future()
    node.create_timer(0.02, lambda: future.done() or future.set_result("done"))
    drain.add_node(node)
    start = time.monotonic()
    spin_until_future_done(drain, future, context=ros_graph.context)
    assert future.result() == "done"
    assert time.monotonic() - start < 1.0


def test_a_node_removed_is_no_longer_drained(ros_graph: RosTestGraph, drain: Any) -> None:
    node: Node = ros_graph.create_node("removed")
    got: list[int] = []
    pub = node.create_publisher(Int64, "x", QOS)
    def on_x(msg: Any) -> None:
        got.append(msg.data)

    sub = node.create_subscription(Int64, "x", on_x, QOS)
    drain.add_node(node)
    assert spin_until(drain, _matched((pub, sub)), timeout_s=10.0).done
    drain.remove_node(node)
    pub.publish(Int64(data=1))
    spin_for(drain, 0.05)
    assert got == []


def test_subscriptions_created_and_destroyed_between_spins_are_seen(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("changing")
    got: dict[str, list[int]] = {"a": [], "b": []}
    pubs = {name: node.create_publisher(Int64, name, QOS) for name in got}
    sub_a = node.create_subscription(Int64, "a", _collect(got["a"]), QOS)
    drain.add_node(node)
    assert spin_until(drain, _matched((pubs["a"], sub_a)), timeout_s=10.0).done
    pubs["a"].publish(Int64(data=1))
    drain.spin_once(timeout_sec=1.0)
    assert got == {"a": [1], "b": []}
    sub_b = node.create_subscription(Int64, "b", _collect(got["b"]), QOS)
    assert spin_until(drain, _matched((pubs["b"], sub_b)), timeout_s=10.0).done
    for k in range(5):
        pubs["b"].publish(Int64(data=k))
    drain.spin_once(timeout_sec=1.0)  # taken by one round (the base path takes one a spin)
    assert got == {"a": [1], "b": [0, 1, 2, 3, 4]}
    node.destroy_subscription(sub_a)
    pubs["a"].publish(Int64(data=3))
    pubs["b"].publish(Int64(data=5))
    spin_for(drain, 0.05)
    assert got == {"a": [1], "b": [0, 1, 2, 3, 4, 5]}


def test_a_subscription_destroyed_or_created_by_a_callback_of_the_round(
        ros_graph: RosTestGraph, drain: Any) -> None:
    """The round goes on past a subscription an earlier callback destroyed (its messages are
    not taken); one an earlier callback created is taken from by a later round."""
    node = ros_graph.create_node("rebuilt")
    got: dict[str, list[int]] = {"first": [], "second": [], "third": []}
    pubs = {name: node.create_publisher(Int64, name, QOS) for name in got}
    made: list[Any] = []

    def first(msg: Any) -> None:
        got["first"].append(msg.data)
        node.destroy_subscription(second_sub)
        made.append(node.create_subscription(Int64, "third",
                                             _collect(got["third"]), QOS))

    first_sub = node.create_subscription(Int64, "first", first, QOS)
    second_sub = node.create_subscription(Int64, "second",
                                          _collect(got["second"]), QOS)
    drain.add_node(node)
    assert spin_until(drain, _matched((pubs["first"], first_sub), (pubs["second"], second_sub)),
                      timeout_s=10.0).done
    pubs["second"].publish(Int64(data=2))
    pubs["first"].publish(Int64(data=1))
    drain.spin_once(timeout_sec=1.0)
    assert got == {"first": [1], "second": [], "third": []}
    [third_sub] = made
    assert spin_until(drain, _matched((pubs["third"], third_sub)), timeout_s=10.0).done
    for k in range(5):
        pubs["third"].publish(Int64(data=k))
    drain.spin_once(timeout_sec=1.0)  # one round
    assert got == {"first": [1], "second": [], "third": [0, 1, 2, 3, 4]}


def test_a_replaced_callback_is_called_from_the_next_round(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("replaced")
    old: list[int] = []
    new: list[tuple[int, int]] = []
    pub = node.create_publisher(Int64, "r", QOS)
    sub = node.create_subscription(Int64, "r", _collect(old), QOS)
    drain.add_node(node)
    assert spin_until(drain, _matched((pub, sub)), timeout_s=10.0).done
    pub.publish(Int64(data=1))
    drain.spin_once(timeout_sec=1.0)

    def with_info(msg: Any, info: Any) -> None:  # a callback of the other signature
        new.append((msg.data, info["publication_sequence_number"]))

    sub.callback = with_info
    pub.publish(Int64(data=2))
    drain.spin_once(timeout_sec=1.0)
    assert old == [1]
    assert [data for data, _ in new] == [2]


class _RefusingGroup(ReentrantCallbackGroup):
    """A callback group of the caller's own, which answers per entity."""

    def __init__(self) -> None:
        super().__init__()
        self.refused: Any = None

    def can_execute(self, entity: Any) -> bool:
        return entity is not self.refused


def test_a_callback_group_that_cannot_execute_is_skipped_until_it_can(
        ros_graph: RosTestGraph, drain: Any) -> None:
    node = ros_graph.create_node("grouped")
    exclusive = MutuallyExclusiveCallbackGroup()
    own = _RefusingGroup()
    got: dict[str, list[int]] = {"x": [], "y": [], "z": []}
    pubs = {name: node.create_publisher(Int64, name, QOS) for name in got}
    subs = {name: node.create_subscription(Int64, name, _collect(got[name]), QOS,
                                           callback_group=group)
            for name, group in (("x", exclusive), ("y", own), ("z", own))}
    busy = node.create_timer(3600.0, lambda: None, callback_group=exclusive)
    drain.add_node(node)
    assert spin_until(drain, _matched(*((pubs[n], subs[n]) for n in got)),
                      timeout_s=10.0).done
    assert exclusive.beginning_execution(busy)  # as while a coroutine of the group awaits
    own.refused = subs["y"]
    for k, name in enumerate(got):
        pubs[name].publish(Int64(data=k))
    spin_for(drain, 0.05)
    assert got == {"x": [], "y": [], "z": [2]}  # the own group asked per subscription
    exclusive.ending_execution(busy)
    own.refused = None
    spin_for(drain, 0.05)
    assert got == {"x": [0], "y": [1], "z": [2]}


def test_coroutine_callbacks_are_served_while_rounds_keep_taking(
        ros_graph: RosTestGraph, drain: Any) -> None:
    """A coroutine callback goes the base executor's way, also through the passes between
    busy rounds, which leave out only the subscriptions the rounds take from."""
    node = ros_graph.create_node("awaiting")
    ping_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    ping = node.create_publisher(Int64, "ping", ping_qos)

    def echo(msg: Any) -> None:  # never idle
        ping.publish(Int64(data=msg.data + 1))

    echo_sub = node.create_subscription(Int64, "ping", echo, ping_qos)
    awaited: list[int] = []

    async def on_async(msg: Any) -> None:
        awaited.append(msg.data)

    async_pub = node.create_publisher(Int64, "async", QOS)
    async_sub = node.create_subscription(Int64, "async", on_async,  # type: ignore[arg-type]
                                         QOS)
    seen_in_poll: list[tuple[bool, bool]] = []
    node.create_timer(0.01, lambda: seen_in_poll.append(  # its own group: the node's is free
        (drain.can_execute(echo_sub), drain.can_execute(async_sub))),
        callback_group=ReentrantCallbackGroup())
    drain.add_node(node)
    assert spin_until(drain, _matched((ping, echo_sub), (async_pub, async_sub)),
                      timeout_s=10.0).done
    ping.publish(Int64(data=0))
    for k in range(5):
        async_pub.publish(Int64(data=k))
    spin_for(drain, 0.3)
    assert awaited == list(range(5))
    assert seen_in_poll and set(seen_in_poll) == {(False, True)}
    assert drain.can_execute(echo_sub)  # outside a poll the base executor may wait on it


def test_a_round_visits_the_nodes_in_the_order_they_were_added(
        ros_graph: RosTestGraph, drain: Any) -> None:
    """Not rclpy's set order, which changes with the process: the sweep adds its nodes in the
    data flow's order, so one round carries messages down the whole chain."""
    names = [f"n{k}" for k in range(6)]
    nodes = {name: ros_graph.create_node(name) for name in names}
    calls: list[str] = []

    def calling(name: str) -> Callable[[Any], None]:
        return lambda msg: calls.append(name)

    pubs, subs = {}, {}
    for name, node in nodes.items():
        pubs[name] = node.create_publisher(Int64, f"t_{name}", QOS)
        subs[name] = node.create_subscription(Int64, f"t_{name}", calling(name), QOS)
    order = ["n3", "n0", "n5", "n1", "n4", "n2"]
    for name in order:
        drain.add_node(nodes[name])
    assert spin_until(drain, _matched(*((pubs[n], subs[n]) for n in names)),
                      timeout_s=10.0).done
    for name in names:
        pubs[name].publish(Int64(data=0))
    drain.spin_once(timeout_sec=1.0)
    assert calls == order
    drain.remove_node(nodes["n3"])
    drain.add_node(nodes["n3"])  # added again: now the last
    calls.clear()
    for name in names:
        pubs[name].publish(Int64(data=1))
    drain.spin_once(timeout_sec=1.0)
    assert calls == [*order[1:], "n3"]
