"""ros_take.take_queued: inside a callback it takes what is waiting, every message once, in
order, on both executors (the events of already-taken messages are skipped by them)."""

from __future__ import annotations

import time

import pytest
from std_msgs.msg import String

from mbc_plant import rig_topics as rt
from mbc_plant.ros_take import take_queued
from tests.ros_harness import ros_test_graph

pytestmark = [pytest.mark.ros]


@pytest.mark.parametrize("kind", ["events", "single"])
def test_take_queued_takes_each_waiting_message_once_in_order(ros_domain_id: int,
                                                              kind: str) -> None:
    n = 600
    with ros_test_graph(domain_id=ros_domain_id, executor_kind=kind) as graph:
        talker, listener = graph.create_node("talker"), graph.create_node("listener")
        received: list[str] = []
        runs: list[int] = []

        def on_message(msg: String) -> None:
            more = take_queued(sub, limit=1000)
            runs.append(1 + len(more))
            received.extend([msg.data, *(m.data for m in more)])

        sub = listener.create_subscription(String, "/take/queued", on_message,
                                           rt.stream_qos())
        publisher = talker.create_publisher(String, "/take/queued", rt.stream_qos())
        graph.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout_s=20.0,
                         what="the listener matched")
        for i in range(n):  # all queued before the executor runs the listener once
            publisher.publish(String(data=str(i)))
        graph.spin_until(lambda: len(received) >= n, timeout_s=20.0, what=f"{n} messages")
        for _ in range(20):  # the executor's leftover events must not deliver anything more
            graph.executor.spin_once(timeout_sec=0.01)
        assert received == [str(i) for i in range(n)]
        assert max(runs) > 1  # some callback really took a run of waiting messages
        assert take_queued(sub, limit=10) == []  # nothing left


def test_take_queued_respects_its_limit(ros_domain_id: int) -> None:
    with ros_test_graph(domain_id=ros_domain_id, executor_kind="events") as graph:
        talker, listener = graph.create_node("talker"), graph.create_node("listener")
        sub = listener.create_subscription(String, "/take/limit", lambda _m: None,
                                           rt.stream_qos(), raw=True)
        publisher = talker.create_publisher(String, "/take/limit", rt.stream_qos())
        graph.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout_s=20.0,
                         what="the listener matched")
        for i in range(5):
            publisher.publish(String(data=str(i)))
        got: list[bytes] = []
        deadline = time.monotonic() + 10.0
        while len(got) < 5 and time.monotonic() < deadline:  # no spinning: only we take
            taken = take_queued(sub, limit=2)
            assert len(taken) <= 2
            got.extend(taken)
            time.sleep(0.01)
        assert all(isinstance(b, bytes) for b in got) and len(got) == 5
