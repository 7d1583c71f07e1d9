"""mbc_plant.private_graph: a private context discovers no one and leaves the environment as
it found it; the cross-process proof is tests/graph/test_private_graph.py."""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator

import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64

from mbc_plant import private_graph
from mbc_plant.private_graph import PrivateGraphError, init_context
from tests.ros_harness import make_executor, spin_for, spin_until

pytestmark = pytest.mark.ros


def _context(*, private: bool, domain_id: int) -> Context:
    return init_context(private=private, context=Context(), args=[], domain_id=domain_id,
                        signal_handler_options=SignalHandlerOptions.NO)


def _append_data(into: list[float], msg: Float64) -> None:
    into.append(msg.data)


@pytest.fixture
def contexts() -> Iterator[list[Context]]:
    made: list[Context] = []
    yield made
    for context in made:
        context.try_shutdown()


def test_the_environment_is_restored_after_a_private_init(
        monkeypatch: pytest.MonkeyPatch, contexts: list[Context], ros_domain_id: int) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.1")
    monkeypatch.delenv("ROS_DISCOVERY_SERVER", raising=False)
    contexts.append(_context(private=True, domain_id=ros_domain_id))
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_STATIC_PEERS"] == "192.0.2.1"
    assert "ROS_DISCOVERY_SERVER" not in os.environ


def test_is_private_names_the_contexts_a_private_init_made(contexts: list[Context],
                                                          ros_domain_id: int) -> None:
    private = _context(private=True, domain_id=ros_domain_id)
    public = _context(private=False, domain_id=ros_domain_id)
    contexts.extend([private, public])
    assert private_graph.is_private(private)
    assert not private_graph.is_private(public)
    assert not private_graph.is_private(Context())  # never initialised


def test_another_rmw_is_refused_naming_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(private_graph, "get_rmw_implementation_identifier",
                        lambda: "rmw_cyclonedds_cpp")
    with pytest.raises(PrivateGraphError, match=r"needs rmw_fastrtps_cpp.*RMW_IMPLEMENTATION "
                                                r"gives rmw_cyclonedds_cpp"):
        init_context(private=True, context=Context(), args=[])


def test_a_private_context_talks_to_itself_and_to_no_other(contexts: list[Context],
                                                           ros_domain_id: int) -> None:
    """Same domain, same process: the private context's own publisher reaches its own
    subscription, a public context's does not, and neither sees the other's node."""
    private = _context(private=True, domain_id=ros_domain_id)
    public = _context(private=False, domain_id=ros_domain_id)
    contexts.extend([private, public])
    executors = [make_executor(c)[0] for c in (private, public)]
    inside, outside = (Node(name, context=c) for name, c in (("inside", private),
                                                            ("outside", public)))
    try:
        got: dict[str, list[float]] = {"inside": [], "outside": []}
        for node, executor in zip((inside, outside), executors, strict=True):
            executor.add_node(node)
            node.create_subscription(Float64, "/x", functools.partial(_append_data,
                                                                      got[node.get_name()]), 10)
        to_inside = inside.create_publisher(Float64, "/x", 10)
        to_outside = outside.create_publisher(Float64, "/x", 10)
        spin_until(executors, lambda: to_inside.get_subscription_count() == 1
                   and to_outside.get_subscription_count() == 1, timeout_s=10,
                   what="each publisher to match its own context's subscription")
        to_inside.publish(Float64(data=1.0))
        to_outside.publish(Float64(data=2.0))
        spin_until(executors, lambda: got == {"inside": [1.0], "outside": [2.0]}, timeout_s=10,
                   what="each message in its own context", diagnostics=lambda: str(got))
        spin_for(executors, 1.0)  # time for a (wrong) discovery to happen
        assert got == {"inside": [1.0], "outside": [2.0]}
        assert to_inside.get_subscription_count() == to_outside.get_subscription_count() == 1
        assert [n for n, _ in inside.get_node_names_and_namespaces()] == ["inside"]
        assert [n for n, _ in outside.get_node_names_and_namespaces()] == ["outside"]
    finally:
        for node, executor in zip((inside, outside), executors, strict=True):
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown()
